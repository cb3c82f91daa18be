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
  sub->add_flag("--diffuse",
                args->diffuse,
                "Predict uniform unit irradiance (one beam power per pixel area) over the field");
  sub->add_option("--pattern",
                  args->pattern_path,
                  "Predict the response to an incident irradiance image (the field's size; one "
                  "channel, or the field's channels; in beam powers per pixel area)")
      ->type_name("IRR.exr");
  sub->add_option("--light",
                  args->light,
                  "Mesh runs: a point light at X,Y,Z mm of POWER laser powers (default 1); --out "
                  "is the picture (EXR) or the coloured mesh (.ply)")
      ->type_name("X,Y,Z[,POWER]");
  sub->add_option("--relight",
                  args->relight_path,
                  "Mesh runs: CSV id,x_mm,y_mm,z_mm,power (as truth/relight.csv); --out is a dir "
                  "of NNNN.exr vertex frames, NNNN_image.exr pictures and NNNN.ply meshes")
      ->type_name("LIST.csv");
  sub->add_option("--view",
                  args->view,
                  "Mesh runs: camera position (and target) in mm; default from +z, framing the "
                  "mesh, looking at the centre of its bounds")
      ->type_name("EX,EY,EZ[,TX,TY,TZ]");
  sub->add_option("--up", args->up, "Mesh runs: the picture's up direction")
      ->type_name("X,Y,Z")
      ->capture_default_str();
  sub->add_option("--fov", args->fov_deg, "Mesh runs: vertical field of view in degrees")
      ->type_name("DEG")
      ->capture_default_str();
  sub->add_option("--size", args->size, "Mesh runs: picture size in pixels")
      ->type_name("WxH")
      ->capture_default_str();
  sub->add_option("--out", args->out_path, "Image to write, or directory with --spots/--relight")
      ->type_name("IMG.exr|OBJ.ply|DIR")
      ->required();
  sub->add_option(
         "--variant", args->variant, "Model variant; default: the one with the lowest error")
      ->type_name("NAME");
  sub->add_option("--cutoff",
                  args->cutoff,
                  "--diffuse/--pattern: skip pairs where a point's model fell below this fraction "
                  "of its value at the smallest sampled distance (1 px); mesh runs: of its value "
                  "at r = 0; 0 keeps every pair")
      ->type_name("FRACTION")
      ->capture_default_str();
  sub->add_option("--threads", args->threads, "--diffuse/--pattern: worker threads; 0 = every core")
      ->type_name("N")
      ->capture_default_str();
  sub->footer(
      "Give exactly one of --spot, --spots, --diffuse, --pattern (planar runs) or --spots,\n"
      "--light, --relight (mesh runs; --spots then reads id,vertex,x_mm,y_mm,z_mm rows).");
  return {sub,
          "lucent render RUN.h5 (--spot X,Y | --spots LIST.csv | --diffuse | --pattern IRR.exr |\n"
          "                --light X,Y,Z[,P] | --relight LIST.csv) --out IMG.exr|DIR\n"
          "                [--variant NAME] [--cutoff FRACTION] [--view EX,EY,EZ[,TX,TY,TZ]]",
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
         "WHAT", args->what, "spots (CSV frame,x_px,y_px,status,name,reason), params or texture (EXR maps)")
      ->required()
      ->check(CLI::IsMember({"spots", "params", "texture"}));
  sub->add_option("--out",
                  args->out_path,
                  "File to write: SPOTS.csv for spots, IMG.exr for texture, a directory for params")
      ->type_name("PATH")
      ->required();
  sub->add_option("--variant",
                  args->variant,
                  "texture: whose texture (default: the variant with the lowest error); params: "
                  "only this variant (default: every variant)")
      ->type_name("NAME");
  sub->footer(
      "params writes DIR/VARIANT/*.exr, one value per lit pixel (float; 0 where a point has no\n"
      "model), with the field's channels (R, G, B) or one channel Y where the variant shares\n"
      "its fall-off:\n"
      "  exponential variants, per segment l = 0..L-1 and term k = 1..K:\n"
      "    c{k}_seg{l}.exr       scale c_k (frame units)\n"
      "    d{k}_seg{l}.exr       fall-off d_k (1/mm)\n"
      "    n_seg{l}.exr          number of terms n\n"
      "    scale.exr             channel scale factors s_ch (shared fall-off only; R, G, B)\n"
      "  dipole variants, per channel: sigma_s.exr, sigma_a.exr (1/mm), eta.exr, log_scale.exr\n"
      "  every variant: status.exr (Y: 0 not done, 1 fitted, 2 failed, 3 interpolated,\n"
      "    4 no samples), log_error.exr (logE per channel, NaN where not measured), rho.exr (the\n"
      "    variant's texture).\n"
      "texture writes one EXR with the field's channels.");
  return {sub,
          "lucent export RUN.h5 spots|params|texture --out PATH [--variant NAME]",
          CheckThenRun<ExportArgs>("export", args, RunExportCommand)};
}

}  // namespace lucent
