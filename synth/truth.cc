#include "synth/truth.h"

#include "storage/errors.h"
#include "storage/exr_io.h"
#include "synth/split_mix.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <set>

namespace lucent {
namespace {

namespace fs = std::filesystem;

// The seed of truth image k, apart from every seed of the sweep's frames.
uint64_t TruthSeed(uint64_t seed, int k) {
  const uint64_t key = SplitMixFinalise(seed ^ 0x7e0757a11ULL);
  return SplitMixFinalise(key + kSplitMixGamma * (static_cast<uint64_t>(k) + 1));
}

bool IsBuiltin(const std::string& entry) { return entry == "edge" || entry == "stripes"; }

// The NAME of an entry: itself for a built-in pattern, the file's stem otherwise.
std::string PatternName(const std::string& entry) {
  return IsBuiltin(entry) ? entry : fs::path(entry).stem().string();
}

// Letters, digits, '_' and '-' only: the name goes into a file name.
bool UsableName(const std::string& name) {
  if (name.empty()) return false;
  for (char c : name) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-')) return false;
  }
  return true;
}

}  // namespace

bool TruthOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& what) {
    if (why) *why = what;
    return false;
  };
  if (paths < 1) return fail("paths must be >= 1");
  std::set<std::string> names;
  for (const std::string& entry : patterns) {
    const std::string name = PatternName(entry);
    if (!IsBuiltin(entry) && fs::path(entry).extension() != ".exr") {
      return fail("pattern '" + entry + "' is neither edge, stripes nor an .exr file");
    }
    if (!UsableName(name)) {
      return fail("pattern '" + entry + "': its name '" + name +
                  "' may hold only letters, digits, '_' and '-'");
    }
    if (!names.insert(name).second) return fail("pattern name '" + name + "' appears twice");
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const TruthOptions& o) {
  os << "TruthOptions{" << (o.diffuse ? "diffuse" : "no diffuse") << ", patterns [";
  for (size_t i = 0; i < o.patterns.size(); ++i) os << (i ? ", " : "") << o.patterns[i];
  return os << "], paths " << o.paths
            << (o.pixel_centres ? ", pixel centres" : ", uniform in pixels") << "}";
}

TruthOptions ParseTruthOptions(const YamlMap& section) {
  TruthOptions o;
  section.Get("diffuse", &o.diffuse);
  section.Get("pixel_centres", &o.pixel_centres);
  section.Get("patterns", &o.patterns);
  // A relative file is resolved against the scene file's folder (as volume.path is).
  const std::string& where = section.where();
  const fs::path scene_dir =
      where.empty() || where.front() == '<' ? fs::path() : fs::path(where).parent_path();
  for (std::string& entry : o.patterns) {
    if (!IsBuiltin(entry) && fs::path(entry).is_relative() && !scene_dir.empty()) {
      entry = (scene_dir / entry).string();
    }
  }
  if (section.Get("paths", &o.paths) && o.paths < 1) section.Fail("paths", "must be >= 1");
  section.CheckAllUsed();
  std::string why;
  if (!o.Check(&why)) section.Fail("patterns", why);
  return o;
}

std::ostream& operator<<(std::ostream& os, const TruthPattern& p) {
  double sum = 0.0;
  for (float e : p.irradiance.per_pixel) sum += e;
  return os << "TruthPattern{" << p.name << ", " << p.irradiance.per_pixel.size()
            << " px, total irradiance " << sum << "}";
}

TruthPattern LoadTruthPattern(const std::string& entry, int width, int height) {
  TruthPattern p;
  p.name = PatternName(entry);
  std::vector<float>& e = p.irradiance.per_pixel;
  e.assign(static_cast<size_t>(width) * height, 0.0f);
  if (entry == "edge" || entry == "stripes") {
    for (int r = 0; r < height; ++r) {
      for (int c = 0; c < width; ++c) {
        const bool lit = entry == "edge" ? c < width / 2 : (c / 2) % 2 == 0;
        e[static_cast<size_t>(r) * width + c] = lit ? 1.0f : 0.0f;
      }
    }
    return p;
  }
  const Frame f = ReadExrFrame(entry, {});
  if (f.width != width || f.height != height) {
    throw DataError(entry + ": the irradiance pattern is " + std::to_string(f.width) + "x" +
                    std::to_string(f.height) + " px, the sweep's frames " + std::to_string(width) +
                    "x" + std::to_string(height));
  }
  const int channels = f.num_channels();
  double sum = 0.0;
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      const float v = f.at(c, r, 0);
      const std::string pixel = "pixel (" + std::to_string(c) + ", " + std::to_string(r) + ")";
      if (!(v >= 0.0f) || !std::isfinite(v)) {
        throw DataError(entry + ": " + pixel + ": irradiance must be finite and >= 0");
      }
      for (int ch = 1; ch < channels; ++ch) {
        if (f.at(c, r, ch) != v) {
          throw DataError(entry + ": " + pixel + ": channels differ (the irradiance must be " +
                          "the same in every channel)");
        }
      }
      e[static_cast<size_t>(r) * width + c] = v;
      sum += v;
    }
  }
  if (!(sum > 0.0)) throw DataError(entry + ": the irradiance is 0 everywhere");
  return p;
}

Frame IrradianceImage(const IrradianceSource& irradiance,
                      int width,
                      int height,
                      const std::vector<std::string>& channels) {
  Frame f = Frame::Zeros(width, height, channels);
  const size_t n = static_cast<size_t>(width) * height;
  for (size_t i = 0; i < n; ++i) {
    const float e = irradiance.per_pixel.empty() ? 1.0f : irradiance.per_pixel[i];
    for (size_t ch = 0; ch < channels.size(); ++ch) f.pixels[i * channels.size() + ch] = e;
  }
  return f;
}

Frame RenderTruth(const Volume& volume,
                  const LaserOptions& laser,
                  const TransportOptions& transport,
                  const CameraOptions& camera,
                  const SpotGeometry& field,
                  const IrradianceSource& irradiance,
                  uint64_t paths,
                  int threads,
                  uint64_t seed) {
  TransportOptions options = transport;
  options.paths = paths;
  options.threads = threads;
  // Early stopping would make the path count depend on the noise of the whole image.
  options.target_rel_noise = 0.0;
  Frame frame = RenderIrradiance(volume, laser, options, field, irradiance, seed, nullptr);
  const double scale = camera.exposure * camera.gain;
  for (float& v : frame.pixels) v = static_cast<float>(v * scale);
  return frame;
}

void AddTruthReflection(const IrradianceSource& irradiance,
                        const SpotReflection& reflection,
                        double scale,
                        Frame* image) {
  if (!(reflection.energy > 0.0)) return;
  const int width = image->width, height = image->height, channels = image->num_channels();
  // Spot positions per pixel axis: the centre, or a midpoint grid over the pixel.
  const int grid = irradiance.pixel_centres ? 1 : 16;
  // The Gaussian beyond this many pixels from its spot is below 1e-9 of its energy (8 sigma).
  const int reach = static_cast<int>(std::ceil(8.0 * reflection.sigma_px)) + 1;
  std::vector<double> sum(static_cast<size_t>(width) * height, 0.0);
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      const double e = irradiance.per_pixel.empty()
                           ? 1.0
                           : irradiance.per_pixel[static_cast<size_t>(r) * width + c];
      if (e == 0.0) continue;
      for (int ky = 0; ky < grid; ++ky) {
        for (int kx = 0; kx < grid; ++kx) {
          SpotReflection spot = reflection;
          spot.x_px = c + (kx + 0.5) / grid;
          spot.y_px = r + (ky + 0.5) / grid;
          const double w = e / (grid * grid);
          for (int yo = std::max(0, r - reach); yo < std::min(height, r + reach + 1); ++yo) {
            for (int xo = std::max(0, c - reach); xo < std::min(width, c + reach + 1); ++xo) {
              sum[static_cast<size_t>(yo) * width + xo] += w * SpotReflectionAt(spot, xo, yo);
            }
          }
        }
      }
    }
  }
  for (size_t i = 0; i < sum.size(); ++i) {
    for (int ch = 0; ch < channels; ++ch) {
      float& v = image->pixels[i * channels + ch];
      v = static_cast<float>(v + scale * sum[i]);
    }
  }
}

void WriteTruthImages(const std::string& truth_dir,
                      const TruthOptions& options,
                      const std::vector<TruthPattern>& patterns,
                      const Volume& volume,
                      const LaserOptions& laser,
                      const TransportOptions& transport,
                      const CameraOptions& camera,
                      const SpotReflection& reflection,
                      const SpotGeometry& field,
                      int threads,
                      uint64_t seed,
                      const std::atomic<bool>* stop) {
  const fs::path dir(truth_dir);
  const std::vector<std::string> channels = volume.channel_names();
  auto stopping = [&] { return stop != nullptr && stop->load(); };
  auto write = [&](const std::string& stem, IrradianceSource irradiance, int k) {
    irradiance.pixel_centres = options.pixel_centres;
    Frame truth = RenderTruth(volume,
                              laser,
                              transport,
                              camera,
                              field,
                              irradiance,
                              options.paths,
                              threads,
                              TruthSeed(seed, k));
    if (camera.first_surface) {
      AddTruthReflection(irradiance, reflection, camera.exposure * camera.gain, &truth);
    }
    WriteExrFrame((dir / (stem + ".exr")).string(), truth, ExrPixelType::kFloat);
    WriteExrFrame((dir / (stem + "_irradiance.exr")).string(),
                  IrradianceImage(irradiance, field.width, field.height, channels),
                  ExrPixelType::kFloat);
  };
  if (options.diffuse && !stopping()) write("diffuse", IrradianceSource{}, 0);
  for (size_t i = 0; i < patterns.size(); ++i) {
    if (stopping()) return;
    write("pattern_" + patterns[i].name, patterns[i].irradiance, static_cast<int>(i) + 1);
  }
}

}  // namespace lucent
