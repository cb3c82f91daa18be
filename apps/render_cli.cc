// The options of `lucent render` and `lucent export`; the work is in render_command.cc.
#include <CLI/CLI.hpp>

#include <memory>

#include "apps/commands.h"
#include "apps/render_command.h"

namespace lucent {

Command RegisterRender(CLI::App* app) {
  auto args = std::make_shared<RenderArgs>();
  CLI::App* sub = app->add_subcommand(
      "render", "Predict the frame for a laser spot or other light");
  sub->add_option("RUN.h5", args->run_path, "Run file written by `lucent fit`")
      ->type_name("FILE")
      ->required();
  sub->add_option("--spot",
                  args->spot_px,
                  "Laser spot at sub-pixel X,Y; --out is one EXR image like a frame")
      ->type_name("X,Y");
  sub->add_option("--spots",
                  args->spots_path,
                  "CSV id,x_px,y_px (as truth/heldout.csv); --out is a dir of NNNN.exr")
      ->type_name("LIST.csv");
  sub->add_flag("--diffuse", args->diffuse, "Predict uniform illumination instead of a spot");
  sub->add_option(
         "--pattern", args->pattern_path, "Predict the response to an incident irradiance image")
      ->type_name("IRR.exr");
  sub->add_option("--out", args->out_path, "Image to write, or directory with --spots")
      ->type_name("IMG.exr|DIR")
      ->required();
  sub->add_option(
         "--variant", args->variant, "Model variant; default: the one with the lowest error")
      ->type_name("NAME");
  sub->footer("Give exactly one of --spot, --spots, --diffuse, --pattern.");
  return {sub,
          "lucent render RUN.h5 (--spot X,Y | --spots LIST.csv | --diffuse | --pattern IRR.exr)\n"
          "                --out IMG.exr|DIR [--variant NAME]",
          CheckThenRun<RenderArgs>("render", args, RunRenderCommand)};
}

Command RegisterExport(CLI::App* app) {
  auto args = std::make_shared<ExportArgs>();
  CLI::App* sub =
      app->add_subcommand("export", "Write what a run file holds as CSV and EXR files");
  sub->add_option("RUN.h5", args->run_path, "Run file written by `lucent fit`")
      ->type_name("FILE")
      ->required();
  sub->add_option(
         "WHAT", args->what, "spots (CSV frame,x_px,y_px,status), params or texture (EXR maps)")
      ->required()
      ->check(CLI::IsMember({"spots", "params", "texture"}));
  sub->add_option("--out", args->out_path, "File to write (SPOTS.csv, or an .exr for the maps)")
      ->type_name("PATH")
      ->required();
  return {sub,
          "lucent export RUN.h5 spots|params|texture --out PATH",
          CheckThenRun<ExportArgs>("export", args, RunExportCommand)};
}

}  // namespace lucent
