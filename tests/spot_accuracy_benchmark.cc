// The spot detector's accuracy against truth/spots.csv and its speed, on whole sweeps (issue 4:
// "spot-detection accuracy in px RMS against truth/spots.csv, target <= 0.05 px on unsaturated
// spots"; docs/performance.md). Every frame of each sweep is decoded and DetectSpot runs on it
// with the options `lucent fit` uses (the default config's detection, the manifest's saturation
// and noise floor; a manifest without a noise floor gets the per-frame estimate here, where the
// fit estimates one floor from the first frames). The errors are split by nodes/spot_accuracy.h
// (interior, edge, saturated). Without arguments it writes and measures the test generator's
// sweeps (tests/sweep_fixture.h: SmallMarbleSweep isotropic and anisotropic, SmallExpSweep, and
// a saturating variant of the marble sweep); with arguments it measures the sweeps named (e.g.
// one from `lucent synth --out DIR`). Not a test: the timings vary with the machine's load.
//
//   build/tests/spot_accuracy_benchmark [--list-over PX] [--fit-sigma] [--no-flux-rule] [--dump
//   CSV] [SWEEP_DIR...]

#include "nodes/fit_config.h"
#include "nodes/spot_accuracy.h"
#include "nodes/spot_detector.h"
#include "storage/errors.h"
#include "storage/exr_io.h"
#include "storage/spots_csv.h"
#include "storage/sweep_manifest.h"
#include "tests/sweep_fixture.h"

#include <cmath>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <string>
#include <vector>

namespace {

using namespace lucent;

// CPU seconds of the calling thread.
double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

// Frames whose error exceeds this are listed (--list-over PX); infinity = none.
double list_over_px = INFINITY;
// --fit-sigma: the beam's sigma fitted in every frame rather than estimated from the sweep.
bool fit_sigma = false;
// --no-flux-rule: no least reflection (detection.min_reflection_flux: -1).
bool flux_rule = true;
// --dump FILE: one CSV row per frame (its truth and its detection) appended to FILE.
std::string dump_path;

void Measure(const std::string& name, const std::string& dir) {
  const SweepManifest manifest = LoadSweepManifest(dir);
  // truth/spots.csv: frame,x_px,y_px with a header.
  std::map<int, SpotRow> truth;
  for (const std::vector<std::string>& row :
       testing::ReadCsv((std::filesystem::path(dir) / "truth" / "spots.csv").string()))
    if (row.size() == 3 && row[0] != "frame")
      truth[std::stoi(row[0])] = SpotRow{std::stoi(row[0]), std::stod(row[1]), std::stod(row[2])};
  if (truth.empty()) throw DataError(dir + "/truth/spots.csv: no spots");
  // truth/bad_frames.csv (analytic sweeps): frame,kind,object,x_px,y_px; the frames whose spot
  // lies beyond the field.
  std::map<int, SpotRow> off_field;
  for (const std::vector<std::string>& row :
       testing::ReadCsv((std::filesystem::path(dir) / "truth" / "bad_frames.csv").string()))
    if (row.size() == 5 && row[1] == "off_field")
      off_field[std::stoi(row[0])] =
          SpotRow{std::stoi(row[0]), std::stod(row[3]), std::stod(row[4])};
  int off_field_located = 0;
  SpotDetectorOptions options = FitConfig{}.detection;
  if (manifest.saturation) options.saturation = *manifest.saturation;
  if (manifest.noise_floor) options.noise_floor = *manifest.noise_floor;
  // The beam's sigma from the frames `lucent fit` estimates it from (--fit-sigma: per frame).
  if (!flux_rule) options.min_reflection_flux = -1.0;
  if (!fit_sigma) {
    std::vector<Frame> sampled_frames;
    for (const size_t i : BeamSampleFrames(manifest.frames.size()))
      sampled_frames.push_back(ReadExrFrame(manifest.frames[i], manifest.channels));
    options = EstimateSweepBeam(options, sampled_frames).options;
  } else {
    options.min_reflection_flux = -1.0;  // (no flux without the beam's sigma)
  }
  SpotAccuracy accuracy;
  std::map<std::string, int> spotless;  // frames without a true spot, by status
  double detect_s = 0.0;
  int frames = 0;
  long long iterations = 0;  // refinement and beam fit, summed over the frames
  Frame first;
  std::ofstream dump;
  if (!dump_path.empty()) {
    const bool fresh = !std::filesystem::exists(dump_path);
    dump.open(dump_path, std::ios::app);
    if (fresh)
      dump << "sweep,frame,truth,true_x,true_y,width,height,status,x_px,y_px,saturated,"
              "clipped_by_edge,reflection_share,reflection_flux\n";
  }
  for (size_t i = 0; i < manifest.frames.size(); ++i) {
    const Frame frame = ReadExrFrame(manifest.frames[i], manifest.channels);
    const double t = ThreadCpuSeconds();
    const SpotDetection d = DetectSpot(frame, options);
    detect_s += ThreadCpuSeconds() - t;
    ++frames;
    iterations += d.iterations;
    if (i == 0) first = frame;
    const auto it = truth.find(static_cast<int>(i));
    if (dump.is_open()) {
      const auto off = off_field.find(static_cast<int>(i));
      const SpotRow* row = it != truth.end()        ? &it->second
                           : off != off_field.end() ? &off->second
                                                    : nullptr;
      dump << dir << ',' << i << ','
           << (it != truth.end()        ? "in_field"
               : off != off_field.end() ? "off_field"
                                        : "none")
           << ',' << (row ? row->x_px : NAN) << ',' << (row ? row->y_px : NAN) << ',' << frame.width
           << ',' << frame.height << ',' << ToString(d.status) << ',' << d.x_px << ',' << d.y_px
           << ',' << d.saturated << ',' << d.clipped_by_edge << ',' << d.reflection_share << ','
           << d.reflection_flux << '\n';
    }
    if (it == truth.end()) {
      ++spotless[std::string(ToString(d.status))];
      if (const auto off = off_field.find(static_cast<int>(i));
          off != off_field.end() && d.found()) {
        ++off_field_located;
        std::cout << "frame " << i << " beyond the field at (" << off->second.x_px << ", "
                  << off->second.y_px << "): " << d << "\n";
      }
      continue;
    }
    accuracy.Add(d, it->second.x_px, it->second.y_px);
    if (!d.found() || std::hypot(d.x_px - it->second.x_px, d.y_px - it->second.y_px) > list_over_px)
      std::cout << "frame " << i << " at (" << it->second.x_px << ", " << it->second.y_px
                << "): " << d << "\n";
  }
  std::cout << "## " << name << ": " << dir << "\n"
            << frames << " frames of " << first.width << " x " << first.height << " px, "
            << first.num_channels() << " channels; detection " << frames / detect_s
            << " frames/s (thread CPU, " << 1e6 * detect_s / frames << " us per frame, "
            << static_cast<double>(iterations) / frames << " iterations per frame), beam sigma "
            << (options.beam_sigma_px > 0.0 ? std::to_string(options.beam_sigma_px) + " px"
                                            : std::string("fitted per frame"))
            << ", least reflection "
            << (options.min_reflection_flux > 0.0 ? std::to_string(options.min_reflection_flux)
                                                  : std::string("off"))
            << "\n"
            << accuracy << "\n";
  if (!off_field.empty())
    std::cout << "spots beyond the field located: " << off_field_located << " of "
              << off_field.size() << "\n";
  for (const auto& [status, n] : spotless)
    std::cout << "frames without a true spot (" << status << "): " << n << "\n";
  std::cout << "\n";
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> dirs;
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--list-over" && i + 1 < argc) {
      list_over_px = std::atof(argv[++i]);
    } else if (std::string(argv[i]) == "--fit-sigma") {
      fit_sigma = true;
    } else if (std::string(argv[i]) == "--dump" && i + 1 < argc) {
      dump_path = argv[++i];
    } else if (std::string(argv[i]) == "--no-flux-rule") {
      flux_rule = false;
    } else {
      dirs.push_back(argv[i]);
    }
  }
  if (!dirs.empty()) {
    for (const std::string& dir : dirs) Measure(dir, dir);
    return 0;
  }
  const std::string root = testing::FreshTempDir("spot_accuracy_benchmark");
  testing::TestSweepOptions saturating = testing::SmallMarbleSweep(false);
  saturating.camera.saturation = 1.0;  // the reflection's peak (~0.5 + glow ~0.3) x 2 clips
  saturating.reflection_energy = 4.0;
  for (const auto& [name, options] :
       {std::pair{"SmallMarbleSweep(isotropic)", testing::SmallMarbleSweep(false)},
        std::pair{"SmallMarbleSweep(anisotropic)", testing::SmallMarbleSweep(true)},
        std::pair{"SmallExpSweep(anisotropic)", testing::SmallExpSweep(true)},
        std::pair{"SmallMarbleSweep, saturating", saturating}}) {
    const std::string dir = (std::filesystem::path(root) / std::to_string(std::hash<std::string>{}(name))).string();
    testing::WriteTestSweep(dir, options);
    Measure(name, dir);
  }
  std::filesystem::remove_all(root);
  return 0;
}
