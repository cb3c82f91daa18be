#include "graph/fit_run.h"

#include <tbb/enumerable_thread_specific.h>
#include <tbb/flow_graph.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>

#include "model/error_metric.h"
#include "model/texture.h"
#include "nodes/fit_variants.h"
#include "nodes/mesh_samples.h"
#include "nodes/noise_floor.h"
#include "nodes/sample_binning.h"
#include "nodes/selection.h"
#include "nodes/spot_detector.h"
#include "storage/errors.h"
#include "storage/exr_io.h"
#include "storage/mesh_sweep.h"
#include "storage/ply.h"

namespace lucent {
namespace {

namespace flow = tbb::flow;
using Clock = std::chrono::steady_clock;

// The fit stage's counters, kept in the run file's progress record so a resumed run reports the
// whole run.
const std::vector<std::string> kCounterNames = {"fit_points",
                                                "fit_points_without_samples",
                                                "fit_fits",
                                                "fit_fits_failed",
                                                "fit_channel_fits_merged",
                                                "fit_anisotropic_fits_skipped",
                                                "fit_profiles_reduced_order"};

std::vector<int64_t> CounterValues(const FitStageCounters& c) {
  return {c.points,
          c.points_without_samples,
          c.fits,
          c.fits_failed,
          c.channel_fits_merged,
          c.anisotropic_fits_skipped,
          c.profiles_reduced_order};
}

FitStageCounters CountersFrom(const RunFile& run) {
  FitStageCounters c;
  int64_t* fields[] = {&c.points,
                       &c.points_without_samples,
                       &c.fits,
                       &c.fits_failed,
                       &c.channel_fits_merged,
                       &c.anisotropic_fits_skipped,
                       &c.profiles_reduced_order};
  for (size_t i = 0; i < kCounterNames.size(); ++i) *fields[i] = run.GetCounter(kCounterNames[i]);
  return c;
}

void StoreCounters(const FitStageCounters& c, RunFile* run) {
  const std::vector<int64_t> values = CounterValues(c);
  for (size_t i = 0; i < kCounterNames.size(); ++i) run->SetCounter(kCounterNames[i], values[i]);
}

FrameStatus ToFrameStatus(SpotStatus status) {
  switch (status) {
    case SpotStatus::kFound:
      return FrameStatus::kSpot;
    case SpotStatus::kNoSpot:
      return FrameStatus::kNoSpot;
    case SpotStatus::kTwoSpots:
      return FrameStatus::kMultipleSpots;
    case SpotStatus::kSaturatedBlobTooLarge:
      return FrameStatus::kSaturatedBlob;
    case SpotStatus::kTooManyBadPixels:
      return FrameStatus::kBadData;
    case SpotStatus::kOutside:
      return FrameStatus::kOutside;
  }
  return FrameStatus::kBadData;
}

// The frame's name as the manifest lists it, relative to the sweep directory.
std::string FrameName(const std::string& sweep_dir, const std::string& path) {
  std::error_code ec;
  const std::filesystem::path rel = std::filesystem::relative(path, sweep_dir, ec);
  std::string name = ec ? std::filesystem::path(path).filename().string() : rel.generic_string();
  if (static_cast<int>(name.size()) > kMaxFrameNameBytes)
    name = name.substr(name.size() - kMaxFrameNameBytes);
  return name;
}

// The field every frame must share: size, data window origin and the manifest's channels.
struct Field {
  int width = 0;
  int height = 0;
  int origin_x = 0;
  int origin_y = 0;
};

// The first of `channels` the header lacks, as "PATH: missing channel 'C' named in SWEEP_YAML
// (has ...)"; empty when it has them all.
std::string MissingChannel(const ExrHeaderInfo& header,
                           const std::vector<std::string>& channels,
                           const std::string& path,
                           const std::string& sweep_yaml) {
  for (const std::string& c : channels) {
    if (std::find(header.channels.begin(), header.channels.end(), c) != header.channels.end())
      continue;
    std::string list;
    for (const std::string& h : header.channels) list += (list.empty() ? "" : ", ") + h;
    return path + ": missing channel '" + c + "' named in " + sweep_yaml + " (has " + list + ")";
  }
  return {};
}

// "W x H at (X, Y)": a data window in words.
std::string WindowText(int width, int height, int origin_x, int origin_y) {
  return std::to_string(width) + " x " + std::to_string(height) + " at (" +
         std::to_string(origin_x) + ", " + std::to_string(origin_y) + ")";
}

// A DataError's message without the "PATH: " it starts with (the frames table names the frame).
std::string WithoutPath(const std::string& message, const std::string& path) {
  return message.rfind(path + ": ", 0) == 0 ? message.substr(path.size() + 2) : message;
}

// Decodes one frame and checks it against the field; nullopt with *status (and *reason, in
// words) set when it is bad.
std::optional<Frame> DecodeFrame(const std::string& path,
                                 const std::vector<std::string>& channels,
                                 const Field& field,
                                 FrameStatus* status,
                                 std::string* reason = nullptr) {
  try {
    const ExrHeaderInfo header = ReadExrHeader(path);
    if (header.width != field.width || header.height != field.height ||
        header.origin_x != field.origin_x || header.origin_y != field.origin_y) {
      *status = FrameStatus::kBadData;
      if (reason)
        *reason = "data window " +
                  WindowText(header.width, header.height, header.origin_x, header.origin_y) +
                  ", not the sweep's " +
                  WindowText(field.width, field.height, field.origin_x, field.origin_y);
      return std::nullopt;
    }
    if (const std::string missing = MissingChannel(header, channels, path, "sweep.yaml");
        !missing.empty()) {
      *status = FrameStatus::kBadData;
      if (reason) *reason = WithoutPath(missing, path);
      return std::nullopt;
    }
    return ReadExrFrame(path, channels);
  } catch (const DataError& e) {
    *status = FrameStatus::kUnreadable;
    if (reason) *reason = WithoutPath(e.what(), path);
    return std::nullopt;
  }
}

// The field of a sweep (RunFit's step 0): the declared data window, or the window most frames
// share (a mesh's frames are N x 1 at the origin the frames share). DataError when no frame's
// header reads with the manifest's channels.
Field SweepField(const std::vector<std::string>& paths,
                 const SweepManifest& manifest,
                 const std::string& sweep_yaml,
                 const MeshSurface* surface) {
  std::map<std::tuple<int, int, int, int>, std::pair<int64_t, int64_t>> windows;  // count, first
  std::string first_problem;
  for (size_t i = 0; i < paths.size(); ++i) {
    ExrHeaderInfo header;
    try {
      header = ReadExrHeader(paths[i]);
    } catch (const DataError& e) {
      if (first_problem.empty()) first_problem = e.what();
      continue;
    }
    const std::string missing = MissingChannel(header, manifest.channels, paths[i], sweep_yaml);
    if (!missing.empty()) {
      if (first_problem.empty()) first_problem = missing;
      continue;
    }
    auto [it, added] = windows.try_emplace(
        std::tuple{header.width, header.height, header.origin_x, header.origin_y},
        std::pair<int64_t, int64_t>{0, static_cast<int64_t>(i)});
    ++it->second.first;
  }
  if (windows.empty()) throw DataError(first_problem);
  auto best = windows.begin();
  for (auto it = windows.begin(); it != windows.end(); ++it)
    if (it->second.first > best->second.first ||
        (it->second.first == best->second.first && it->second.second < best->second.second))
      best = it;
  const auto [width, height, origin_x, origin_y] = best->first;
  if (surface != nullptr) return Field{surface->num_vertices(), 1, origin_x, origin_y};
  if (manifest.data_window) {
    const std::vector<int>& w = *manifest.data_window;
    return Field{w[2] - w[0] + 1, w[3] - w[1] + 1, w[0], w[1]};
  }
  return Field{width, height, origin_x, origin_y};
}

// Why detection skipped a frame, in words.
std::string DetectionReason(const SpotDetection& spot) {
  switch (spot.status) {
    case SpotStatus::kFound:
      return {};
    case SpotStatus::kNoSpot:
      return "no spot (laser off or occluded?)";
    case SpotStatus::kTwoSpots:
      return "more than one spot";
    case SpotStatus::kSaturatedBlobTooLarge:
      if (spot.clipped_by_edge)
        return "saturated blob of " + std::to_string(spot.saturated_area_px) +
               " px cut by the field's edge, too little of its rim to place the spot";
      return "saturated blob of " + std::to_string(spot.saturated_area_px) +
             " px, too large for a spot";
    case SpotStatus::kTooManyBadPixels:
      return "too many bad pixels (" + std::to_string(spot.non_finite_values) +
             " non-finite values, " + std::to_string(spot.hot_pixels) + " hot pixels)";
    case SpotStatus::kOutside:
      return "the spot's centre lies outside the field";
  }
  return std::string(ToString(spot.status));
}

// The pixel xo of a stored sample: its centre lies at spot + r (cos theta, sin theta) / pitch.
int SamplePixel(double spot_x, double spot_y, double r_mm, double theta, double pitch, int width,
                int height) {
  const double r_px = r_mm / pitch;
  const int x = static_cast<int>(std::lround(spot_x + r_px * std::cos(theta) - 0.5));
  const int y = static_cast<int>(std::lround(spot_y + r_px * std::sin(theta) - 0.5));
  if (x < 0 || y < 0 || x >= width || y >= height) return -1;
  return y * width + x;
}

// A point's stored samples, its spot and every variant's result, read by one thread.
struct StoredPoint {
  int64_t seq = 0;
  int point = 0;
  double spot_x = 0.0;
  double spot_y = 0.0;
  PointSamples samples;
  std::vector<PointResult> results;
  // The exit pixel (planar) or vertex (mesh) of every sample; -1 where it is unknown.
  std::vector<int32_t> exit;
};

// The exit pixels or vertices of a stored point's samples (computed in the worker threads).
using ExitLocator = std::function<std::vector<int32_t>(const StoredPoint&)>;

// Runs `work` over every lit point with samples: the reads happen in one thread (the run file
// is single-threaded), the work in parallel, at most `in_flight` points alive at once.
void ForEachStoredPoint(const RunFile& run,
                        const std::vector<int>& points,
                        const std::vector<FrameRecord>& frames,
                        const std::vector<int32_t>& selection,
                        int in_flight,
                        const std::atomic<bool>* stop,
                        const ExitLocator& locate,
                        const std::function<void(const StoredPoint&)>& work) {
  flow::graph g;
  size_t next = 0;
  const int variants = static_cast<int>(run.info().variants.size());
  flow::input_node<std::shared_ptr<StoredPoint>> source(
      g, [&](tbb::flow_control& fc) -> std::shared_ptr<StoredPoint> {
        while (next < points.size()) {
          if (stop && stop->load()) break;
          const int p = points[next];
          auto item = std::make_shared<StoredPoint>();
          item->seq = static_cast<int64_t>(next++);
          item->point = p;
          const FrameRecord& f = frames[selection[p]];
          item->spot_x = f.spot_x_px;
          item->spot_y = f.spot_y_px;
          item->samples = run.ReadPointSamples(p);
          for (int v = 0; v < variants; ++v) item->results.push_back(run.ReadPointResult(v, p));
          return item;
        }
        fc.stop();
        return nullptr;
      });
  flow::limiter_node<std::shared_ptr<StoredPoint>> limiter(g, in_flight);
  flow::function_node<std::shared_ptr<StoredPoint>, flow::continue_msg> worker(
      g, flow::unlimited, [&](const std::shared_ptr<StoredPoint>& item) {
        item->exit = locate(*item);
        work(*item);
        return flow::continue_msg();
      });
  flow::make_edge(source, limiter);
  flow::make_edge(limiter, worker);
  flow::make_edge(worker, limiter.decrementer());
  source.activate();
  g.wait_for_all();
}

// A reporter that forwards progress at most every 0.5 s (and always at the end of a stage).
class Progress {
 public:
  explicit Progress(const std::function<void(const FitProgress&)>& sink) : sink_(sink) {}
  void Report(const std::string& stage, int64_t done, int64_t total, bool force = false) {
    if (!sink_) return;
    const auto now = Clock::now();
    if (!force && done < total && now - last_ < std::chrono::milliseconds(500)) return;
    last_ = now;
    sink_({stage, done, total});
  }

 private:
  const std::function<void(const FitProgress&)>& sink_;
  Clock::time_point last_{};
};

}  // namespace

std::string SweepFingerprint(const std::string& sweep_dir, const SweepManifest& manifest) {
  std::ostringstream out;
  out.precision(17);
  out << manifest.format << "\nkind " << ToString(manifest.kind) << "\npixel_pitch_mm "
      << manifest.pixel_pitch_mm << "\nchannels";
  for (const std::string& c : manifest.channels) out << " " << c;
  out << "\nnoise_floor " << (manifest.noise_floor ? std::to_string(*manifest.noise_floor) : "-")
      << "\nsaturation " << (manifest.saturation ? std::to_string(*manifest.saturation) : "-")
      << "\nframes " << manifest.frames.size() << "\n";
  for (const std::string& f : {manifest.mesh_path, manifest.lights_path}) {
    if (f.empty()) continue;
    std::error_code ec;
    const auto size = std::filesystem::file_size(f, ec);
    out << FrameName(sweep_dir, f) << " " << (ec ? -1 : static_cast<int64_t>(size)) << "\n";
  }
  for (const std::string& f : manifest.frames) {
    std::error_code ec;
    const auto size = std::filesystem::file_size(f, ec);
    out << FrameName(sweep_dir, f) << " " << (ec ? -1 : static_cast<int64_t>(size)) << "\n";
  }
  return out.str();
}

std::ostream& operator<<(std::ostream& os, const FitRunSummary& s) {
  os << "FitRunSummary{frames=" << s.frames << " (spot " << s.frames_spot << ", used "
     << s.frames_used << ", superseded " << s.frames_superseded << ", outside " << s.frames_outside
     << ", no spot " << s.frames_no_spot << ", multiple spots " << s.frames_multiple_spots
     << ", saturated blob " << s.frames_saturated_blob << ", unreadable " << s.frames_unreadable
     << ", bad data " << s.frames_bad_data << "), points=" << s.points << "/" << s.pixels
     << ", samples=" << s.samples << ", " << s.fitting << ", noise_floor=" << s.noise_floor
     << (s.noise_floor_estimated ? " (estimated)" : "") << ", beam_sigma_px=" << s.beam_sigma_px
     << (s.beam_sigma_estimated ? " (estimated)" : "")
     << ", min_reflection_flux=" << s.min_reflection_flux << ", seconds=" << s.seconds
     << (s.stopped ? ", stopped" : "") << "}";
  return os;
}

FitRunSummary RunFit(const FitRunOptions& options) {
  const auto start = Clock::now();
  const FitConfig& config = options.config;
  std::string why;
  if (!config.Check(&why)) throw ConfigError("fit config: " + why);
  const SweepManifest& manifest = options.manifest;
  const std::vector<std::string>& paths = manifest.frames;
  const std::string sweep_yaml = SweepManifestPath(options.sweep_dir);
  if (paths.empty()) throw DataError(sweep_yaml + ": the frame list is empty");
  // A mesh sweep (docs/mesh.md): the surface, and where each frame's laser hit.
  const bool is_mesh = manifest.kind == SweepKind::kMesh;
  std::optional<MeshSurface> surface;
  MeshRunGeometry geometry;
  if (is_mesh) {
    surface = MeshSurface::Of(ReadPly(manifest.mesh_path).mesh);
    geometry.mesh = surface->mesh;
    const double nan = std::numeric_limits<double>::quiet_NaN();
    geometry.frame_vertex.assign(paths.size(), -1);
    geometry.frame_position_mm.assign(paths.size(), Vec3{nan, nan, nan});
    for (const MeshLightRow& row :
         ReadMeshLightsCsv(manifest.lights_path, "frame", surface->num_vertices())) {
      if (row.frame >= static_cast<int>(paths.size()))
        throw DataError(manifest.lights_path + ": frame " + std::to_string(row.frame) +
                        " is not in the sweep (" + std::to_string(paths.size()) + " frames)");
      geometry.frame_vertex[row.frame] = row.vertex;
      geometry.frame_position_mm[row.frame] = row.position_mm;
    }
  }
  std::unique_ptr<tbb::global_control> threads;
  if (config.pipeline.threads > 0)
    threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                    config.pipeline.threads);
  const std::atomic<bool>* stop = options.stop;
  auto stopped = [stop] { return stop && stop->load(); };
  Progress progress(options.progress);

  // 0. The field: the data window sweep.yaml declares, or else the one most frames share whose
  // headers read and have the manifest's channels (ties: the earliest), so that an odd frame is
  // skipped (SPEC.md §5), even the first. A sweep where no frame reads is refused here with the
  // first frame's own message, rather than every frame being skipped.
  const Field field = SweepField(paths, manifest, sweep_yaml, is_mesh ? &*surface : nullptr);
  const double saturation =
      manifest.saturation ? *manifest.saturation : std::numeric_limits<double>::infinity();

  FitRunSummary summary;
  // What a run that stops early returns: everything is committed and --resume continues.
  auto stopped_run = [&summary, start] {
    summary.stopped = true;
    summary.seconds = std::chrono::duration<double>(Clock::now() - start).count();
    return summary;
  };
  double noise_floor = manifest.noise_floor ? *manifest.noise_floor : 0.0;
  if (!manifest.noise_floor) {
    // The noise floor from the first frames, far from their spots: deterministic, so a resumed
    // run finds the same value.
    NoiseFloorOptions noise = config.noise;
    noise.saturation = saturation;
    NoiseFloorEstimator estimator(noise);
    SpotDetectorOptions detect = config.detection;
    detect.saturation = saturation;
    const int n = std::min<int>(static_cast<int>(paths.size()), noise.max_frames);
    for (int i = 0; i < n; ++i) {
      FrameStatus status;
      const std::optional<Frame> frame = DecodeFrame(paths[i], manifest.channels, field, &status);
      if (!frame) continue;
      double spot_x = std::numeric_limits<double>::quiet_NaN(), spot_y = spot_x;
      if (is_mesh) {
        if (geometry.frame_vertex[i] >= 0) {
          spot_x = MeshSpotX(geometry.frame_vertex[i]);
          spot_y = kMeshSpotY;
        }
      } else if (const SpotDetection spot = DetectSpot(*frame, detect); spot.found()) {
        spot_x = spot.x_px;
        spot_y = spot.y_px;
      }
      estimator.Add(*frame, spot_x, spot_y);
    }
    noise_floor = estimator.Estimate().noise_floor;
    summary.noise_floor_estimated = true;
  }
  summary.noise_floor = noise_floor;

  // The detector's options, with what the sweep says: saturation, noise floor and, unless the
  // config sets them, the laser beam's sigma and the least reflection of a spot
  // (EstimateSweepBeam; deterministic, so a resumed run finds the same values).
  SpotDetectorOptions detect = config.detection;
  detect.saturation = saturation;
  detect.noise_floor = noise_floor;
  if (is_mesh) {
    // (A mesh's reflection changes with the surface's angle to the laser and the camera.)
    detect.min_reflection_flux = -1.0;
  } else if (detect.beam_sigma_px == 0.0 || detect.min_reflection_flux == 0.0) {
    std::vector<Frame> sampled_frames;
    for (const size_t i : BeamSampleFrames(paths.size())) {
      FrameStatus status;
      if (std::optional<Frame> frame = DecodeFrame(paths[i], manifest.channels, field, &status))
        sampled_frames.push_back(std::move(*frame));
    }
    const SweepBeam beam = EstimateSweepBeam(detect, sampled_frames);
    detect = beam.options;
    summary.beam_sigma_estimated = beam.beam_sigma_estimated;
    summary.min_reflection_flux_estimated = beam.min_reflection_flux_estimated;
    summary.reflection_spread = beam.reflection_spread;
  }
  summary.beam_sigma_px = is_mesh ? 0.0 : detect.beam_sigma_px;
  summary.min_reflection_flux = std::max(detect.min_reflection_flux, 0.0);

  RunInfo info;
  info.sweep_fingerprint = SweepFingerprint(options.sweep_dir, manifest);
  // The config's identity without the settings that do not change the results (threads, the
  // frames in flight), so that `--resume --threads N` continues a run started with other ones.
  FitConfig identity = config;
  identity.pipeline.threads = 0;
  identity.pipeline.frames_in_flight = FitConfig{}.pipeline.frames_in_flight;
  info.config_fingerprint = identity.CanonicalText();
  info.width = field.width;
  info.height = field.height;
  info.channels = manifest.channels;
  info.pixel_pitch_mm = is_mesh ? 1.0 : manifest.pixel_pitch_mm;
  if (is_mesh) info.mesh = geometry;
  info.noise_floor = noise_floor;
  info.saturation = saturation;
  info.variants = config.VariantSpecs();
  info.counter_names = kCounterNames;
  RunFileOptions file_options;
  file_options.overwrite_foreign = options.overwrite_foreign;
  RunFile run = options.resume ? RunFile::Resume(options.run_path, info)
                               : RunFile::Create(options.run_path, info, file_options);
  const int num_variants = static_cast<int>(info.variants.size());
  const int channels = info.num_channels();
  summary.variants = info.variants;
  summary.pixels = info.num_points();
  summary.frames = static_cast<int64_t>(paths.size());
  const int in_flight = config.pipeline.frames_in_flight;
  const int commit_every = config.pipeline.commit_every;

  // 1. Detection, from the first frame the run file has not committed.
  const int64_t first_frame = run.NumFrames();
  if (first_frame < summary.frames && !stopped()) {
    flow::graph g;
    int64_t next = first_frame;
    flow::input_node<int64_t> source(g, [&](tbb::flow_control& fc) -> int64_t {
      if (next >= summary.frames || stopped()) {
        fc.stop();
        return 0;
      }
      return next++;
    });
    flow::limiter_node<int64_t> limiter(g, in_flight);
    flow::function_node<int64_t, FrameRecord> detector(g, flow::unlimited, [&](int64_t i) {
      FrameRecord record;
      record.index = static_cast<int32_t>(i);
      record.name = FrameName(options.sweep_dir, paths[i]);
      FrameStatus status = FrameStatus::kSpot;
      const std::optional<Frame> frame =
          DecodeFrame(paths[i], manifest.channels, field, &status, &record.reason);
      if (!frame) {
        record.status = status;
        return record;
      }
      if (is_mesh) {
        // The spot of a vertex frame is given, not detected: its lit vertex.
        const int v = geometry.frame_vertex[i];
        record.status = v >= 0 ? FrameStatus::kSpot : FrameStatus::kNoSpot;
        if (v >= 0) {
          record.spot_x_px = MeshSpotX(v);
          record.spot_y_px = kMeshSpotY;
          record.quality = 1.0;
        }
        return record;
      }
      const SpotDetection spot = DetectSpot(*frame, detect);
      record.status = ToFrameStatus(spot.status);
      record.reason = DetectionReason(spot);
      // An outside spot keeps its position (`lucent export spots` shows where it was).
      if (spot.found() || spot.status == SpotStatus::kOutside) {
        record.spot_x_px = spot.x_px;
        record.spot_y_px = spot.y_px;
        record.quality = spot.quality;
      }
      return record;
    });
    flow::sequencer_node<FrameRecord> order(
        g, [first_frame](const FrameRecord& r) { return static_cast<size_t>(r.index - first_frame); });
    // Commits after every (4 commit_every)-th frame counted from frame 0, not from this
    // invocation's first frame, so a resumed run commits where an uninterrupted one does.
    flow::function_node<FrameRecord, flow::continue_msg> writer(
        g, flow::serial, [&](const FrameRecord& r) {
          run.AppendFrame(r);
          if ((r.index + 1) % (4 * commit_every) == 0) run.Commit();
          progress.Report("detection", r.index + 1, summary.frames);
          return flow::continue_msg();
        });
    flow::make_edge(source, limiter);
    flow::make_edge(limiter, detector);
    flow::make_edge(detector, order);
    flow::make_edge(order, writer);
    flow::make_edge(writer, limiter.decrementer());
    source.activate();
    g.wait_for_all();
    if (run.NumFrames() != run.NumFramesDone()) run.Commit();
    progress.Report("detection", run.NumFrames(), summary.frames, true);
  }
  const std::vector<FrameRecord> frames = run.ReadFrames();
  // Outside the field: by detection (FrameStatus::kOutside) or, for a spot found inside the
  // frame, by the selection (a field smaller than the frame).
  int64_t detected_outside = 0, selected_outside = 0;
  for (const FrameRecord& f : frames) {
    if (f.status != FrameStatus::kSpot) {
      ++summary.frames_skipped;
      if (summary.skipped_frames.size() < static_cast<size_t>(kListedSkippedFrames))
        summary.skipped_frames.push_back(f);
    }
    switch (f.status) {
      case FrameStatus::kSpot:
        ++summary.frames_spot;
        break;
      case FrameStatus::kNoSpot:
        ++summary.frames_no_spot;
        break;
      case FrameStatus::kMultipleSpots:
        ++summary.frames_multiple_spots;
        break;
      case FrameStatus::kSaturatedBlob:
        ++summary.frames_saturated_blob;
        break;
      case FrameStatus::kUnreadable:
        ++summary.frames_unreadable;
        break;
      case FrameStatus::kBadData:
        ++summary.frames_bad_data;
        break;
      case FrameStatus::kOutside:
        ++detected_outside;
        break;
    }
  }
  if (static_cast<int64_t>(frames.size()) < summary.frames) {
    return stopped_run();
  }
  if (summary.frames_spot == 0)
    throw DataError(options.sweep_dir + ": no frame shows a laser spot (" +
                    std::to_string(summary.frames) + " frames: " +
                    std::to_string(summary.frames_no_spot) + " without a spot, " +
                    std::to_string(summary.frames_unreadable) + " unreadable, " +
                    std::to_string(detected_outside) + " with the spot outside the field, " +
                    std::to_string(summary.frames_bad_data + summary.frames_multiple_spots +
                                   summary.frames_saturated_blob) +
                    " otherwise unusable)");

  // 2. Selection: offered in frame order, so the winners do not depend on decode order. A mesh
  // vertex takes the frame of the closest light.
  std::vector<int32_t> selection;
  if (is_mesh) {
    std::vector<bool> usable(frames.size(), false);
    for (const FrameRecord& f : frames) usable[f.index] = f.status == FrameStatus::kSpot;
    selection = SelectClosestLights(*surface, usable, geometry.frame_position_mm);
  } else {
    SelectionTable table(field.width, field.height);
    for (const FrameRecord& f : frames) {
      if (f.status != FrameStatus::kSpot) continue;
      const SelectionUpdate u = table.Offer(f.index, f.spot_x_px, f.spot_y_px);
      if (u.outcome == SelectionOutcome::kOutside) ++selected_outside;
    }
    selection.resize(table.frame().size());
    for (size_t p = 0; p < selection.size(); ++p)
      selection[p] = static_cast<int32_t>(table.frame()[p]);
  }
  if (run.HasSelection()) {
    if (run.ReadSelection() != selection)
      throw DataError(options.run_path + ": its selection differs from the sweep's frames");
  } else {
    run.WriteSelection(selection);
    run.Commit();
  }
  std::vector<int> lit;
  for (size_t p = 0; p < selection.size(); ++p)
    if (selection[p] >= 0) lit.push_back(static_cast<int>(p));
  summary.points = static_cast<int64_t>(lit.size());
  summary.frames_used = summary.points;
  if (is_mesh) {
    // Vertices share a light where lights are sparser than vertices.
    std::vector<int32_t> used(selection.begin(), selection.end());
    std::sort(used.begin(), used.end());
    used.erase(std::unique(used.begin(), used.end()), used.end());
    summary.frames_used = static_cast<int64_t>(used.size()) - (used.front() < 0 ? 1 : 0);
  }
  summary.frames_outside = detected_outside + selected_outside;
  summary.frames_superseded = summary.frames_spot - summary.frames_used - selected_outside;

  // 3. Fitting: the lit points the run file does not hold yet.
  // todo_rank: a point's place among the lit points. Commits fall after every commit_every-th
  // lit point counted from the first, not from this invocation's first, so that a resumed run
  // commits where an uninterrupted one does (docs/run-file.md).
  std::vector<int> todo;
  std::vector<int64_t> todo_rank;
  for (size_t i = 0; i < lit.size(); ++i) {
    const int p = lit[i];
    bool done = run.HasSamples(p);
    for (int v = 0; v < num_variants && done; ++v)
      done = run.GetPointStatus(v, p) != PointStatus::kNotDone;
    if (!done) {
      todo.push_back(p);
      todo_rank.push_back(static_cast<int64_t>(i));
    }
  }
  SampleBinningOptions binning = config.binning;
  binning.pixel_pitch_mm = is_mesh ? 1.0 : manifest.pixel_pitch_mm;
  binning.noise_floor = noise_floor;
  binning.saturation = saturation;
  binning.num_segments = 1;
  for (const VariantSpec& v : info.variants)
    binning.num_segments = std::max(binning.num_segments, v.num_segments);
  if (!binning.Check(&why)) throw ConfigError("fit config: binning: " + why);
  FitStageCounters counters = CountersFrom(run);
  // Fitting time per variant in this process (a resumed run counts only its own points).
  std::vector<double> fit_seconds(num_variants, 0.0);
  int64_t points_timed = 0;
  if (!todo.empty() && !stopped()) {
    struct Fitted {
      size_t seq = 0;
      int point = 0;
      bool have_samples = false;
      PointSamples samples;
      std::vector<PointResult> results;
      FitStageCounters counters;
      std::vector<double> variant_seconds;
    };
    flow::graph g;
    size_t next = 0;
    flow::input_node<size_t> source(g, [&](tbb::flow_control& fc) -> size_t {
      if (next >= todo.size() || stopped()) {
        fc.stop();
        return 0;
      }
      return next++;
    });
    flow::limiter_node<size_t> limiter(g, in_flight);
    flow::function_node<size_t, std::shared_ptr<Fitted>> fitter(
        g, flow::unlimited, [&](size_t seq) {
          auto out = std::make_shared<Fitted>();
          out->seq = seq;
          out->point = todo[seq];
          const int x = out->point % field.width, y = out->point / field.width;
          const FrameRecord& f = frames[selection[out->point]];
          FrameStatus status;
          const std::optional<Frame> frame =
              DecodeFrame(paths[f.index], manifest.channels, field, &status);
          if (frame) {
            BinnedSamples binned =
                is_mesh ? BinMeshSamples(*frame,
                                         *surface,
                                         MeshSpotVertex(f.spot_x_px),
                                         geometry.frame_position_mm[f.index],
                                         binning)
                        : BinSamples(*frame, f.spot_x_px, f.spot_y_px, x, y, binning);
            out->samples = std::move(binned.samples);
          } else {
            out->samples.num_channels = channels;
          }
          RunFile::RoundToStored(&out->samples);
          out->variant_seconds.assign(info.variants.size(), 0.0);
          out->results = is_mesh ? FitMeshVariants(out->samples,
                                                   info.variants,
                                                   config.fitting,
                                                   surface->mean_edge_mm,
                                                   config.mesh,
                                                   &out->counters,
                                                   &out->variant_seconds)
                                 : FitVariants(out->samples,
                                               info.variants,
                                               config.fitting,
                                               &out->counters,
                                               &out->variant_seconds);
          // A "converged" exponential fit with non-finite parameters or without a scale per
          // channel (seen for Eq. 5 with 8 segments on a border point whose segment has no
          // samples) would poison the texture and the errors: it is a failed fit, interpolated.
          for (size_t v = 0; v < out->results.size(); ++v) {
            PointResult& r = out->results[v];
            if (r.status != PointStatus::kFitted ||
                info.variants[v].kind != VariantKind::kExponential)
              continue;
            bool finite = !r.model.shared_falloff ||
                          static_cast<int>(r.model.channel_scale.size()) == channels;
            for (double s : r.model.channel_scale) finite = finite && std::isfinite(s);
            for (const ExpProfile& prof : r.model.profiles)
              for (int k = 0; k < prof.num_terms(); ++k)
                finite = finite && std::isfinite(prof.c[k]) &&
                         std::isfinite(prof.falloff_per_mm[k]);
            if (!finite) {
              r.status = PointStatus::kFailed;
              ++out->counters.fits_failed;
            }
          }
          return out;
        });
    flow::sequencer_node<std::shared_ptr<Fitted>> order(
        g, [](const std::shared_ptr<Fitted>& f) { return f->seq; });
    int64_t written = 0;
    bool uncommitted = false;
    flow::function_node<std::shared_ptr<Fitted>, flow::continue_msg> writer(
        g, flow::serial, [&](const std::shared_ptr<Fitted>& f) {
          // A point whose samples are committed was counted in that commit: it is back only
          // because a later update of one of its results was rolled back.
          const bool first = !run.HasSamples(f->point);
          if (first) run.WritePointSamples(f->point, f->samples);
          for (int v = 0; v < num_variants; ++v)
            if (run.GetPointStatus(v, f->point) == PointStatus::kNotDone)
              run.WritePointResult(v, f->point, f->results[v]);
          if (first) counters.Add(f->counters);
          for (int v = 0; v < num_variants; ++v) fit_seconds[v] += f->variant_seconds[v];
          ++written;
          uncommitted = true;
          if ((todo_rank[f->seq] + 1) % commit_every == 0) {
            StoreCounters(counters, &run);
            run.Commit();
            uncommitted = false;
          }
          progress.Report("fitting",
                          static_cast<int64_t>(lit.size() - todo.size()) + written,
                          static_cast<int64_t>(lit.size()));
          return flow::continue_msg();
        });
    flow::make_edge(source, limiter);
    flow::make_edge(limiter, fitter);
    flow::make_edge(fitter, order);
    flow::make_edge(order, writer);
    flow::make_edge(writer, limiter.decrementer());
    source.activate();
    g.wait_for_all();
    if (uncommitted) {
      StoreCounters(counters, &run);
      run.Commit();
    }
    progress.Report("fitting",
                    static_cast<int64_t>(lit.size() - todo.size()) + written,
                    static_cast<int64_t>(lit.size()),
                    true);
    if (written < static_cast<int64_t>(todo.size())) {
      return stopped_run();
    }
    points_timed = written;
  }
  summary.fitting = counters;

  // 3b. Failed fits are filtered out and take the parameters of the nearest fitted point of the
  // same variant (within max_interpolation_px; ties to the lower index), recorded as
  // interpolated. Deterministic, so a resumed run interpolates the same.
  constexpr int kMaxInterpolationPx = 3;
  for (int v = 0; v < num_variants; ++v) {
    const std::vector<PointStatus> statuses = run.ReadPointStatuses(v);
    // Which vertices a failed one may copy from (mesh runs): the statuses as read, once.
    std::vector<bool> fitted(is_mesh ? statuses.size() : 0);
    for (size_t q = 0; q < fitted.size(); ++q) fitted[q] = statuses[q] == PointStatus::kFitted;
    int64_t updated = 0;
    for (int p : lit) {
      if (statuses[p] != PointStatus::kFailed) continue;
      const int px = p % field.width, py = p / field.width;
      int best = -1, best_d2 = std::numeric_limits<int>::max();
      if (is_mesh) {
        // The nearest fitted vertex through the mesh, at most as many edges away as the planar
        // search reaches pixels.
        best = NearestFittedVertex(*surface, fitted, p, kMaxInterpolationPx);
      }
      for (int dy = -kMaxInterpolationPx; dy <= kMaxInterpolationPx && !is_mesh; ++dy)
        for (int dx = -kMaxInterpolationPx; dx <= kMaxInterpolationPx; ++dx) {
          const int x = px + dx, y = py + dy;
          if (x < 0 || y < 0 || x >= field.width || y >= field.height) continue;
          const int q = y * field.width + x, d2 = dx * dx + dy * dy;
          if (statuses[q] != PointStatus::kFitted) continue;
          if (d2 < best_d2 || (d2 == best_d2 && q < best)) {
            best = q;
            best_d2 = d2;
          }
        }
      if (best < 0) continue;
      PointResult r = run.ReadPointResult(v, best);
      r.status = PointStatus::kInterpolated;
      r.log_error.clear();
      run.UpdatePointResult(v, p, r);
      if (++updated % commit_every == 0) run.Commit();
    }
    if (updated > 0) run.Commit();
  }
  summary.samples = 0;
  for (int p : lit) summary.samples += run.GetSampleRange(p).count;
  if (run.HasTexture() && run.HasSummary()) {
    // A finished run, resumed again: nothing is left to do and nothing is written.
    summary.variant_summary = run.ReadSummary();
    summary.seconds = std::chrono::duration<double>(Clock::now() - start).count();
    return summary;
  }

  // 4. Texture per variant (Eq. 6): exact sums, so per-thread estimators merge in any order.
  TextureOptions texture_options;
  texture_options.min_value = config.texture.min_noise_multiple * noise_floor;
  texture_options.max_value = std::isfinite(saturation)
                                  ? config.texture.max_saturation_fraction * saturation
                                  : std::numeric_limits<double>::max();
  const double pitch = manifest.pixel_pitch_mm;
  // On a mesh the texture's inner radius is in mean edge lengths.
  const double min_radius_mm =
      config.texture.min_radius_px * (is_mesh ? surface->mean_edge_mm : pitch);
  const ExitLocator locate = [&](const StoredPoint& p) {
    std::vector<int32_t> exit(p.samples.size(), -1);
    if (!is_mesh) {
      for (int i = 0; i < p.samples.size(); ++i)
        exit[i] = SamplePixel(p.spot_x, p.spot_y, p.samples.r_mm[i], p.samples.theta[i], pitch,
                              field.width, field.height);
      return exit;
    }
    // The stored samples of a vertex keep no vertex index: binning the frame again gives the
    // same samples in the same order, and with them their exit vertices.
    const FrameRecord& f = frames[selection[p.point]];
    FrameStatus status;
    const std::optional<Frame> frame =
        DecodeFrame(paths[f.index], manifest.channels, field, &status);
    if (!frame) return exit;
    BinnedSamples b = BinMeshSamples(*frame, *surface, MeshSpotVertex(f.spot_x_px),
                                     geometry.frame_position_mm[f.index], binning);
    if (b.size() == p.samples.size()) exit = std::move(b.pixel);
    return exit;
  };
  auto make_estimators = [&] {
    std::vector<TextureEstimator> e;
    for (int v = 0; v < num_variants; ++v)
      e.emplace_back(field.width, field.height, channels, texture_options);
    return e;
  };
  tbb::enumerable_thread_specific<std::vector<TextureEstimator>> partial(make_estimators);
  ForEachStoredPoint(run, lit, frames, selection, in_flight, stop, locate,
                     [&](const StoredPoint& p) {
    std::vector<TextureEstimator>& est = partial.local();
    const PointSamples& s = p.samples;
    PointEvaluator evaluate(s, channels);
    std::vector<double> rd(static_cast<size_t>(s.size()) * channels);  // sample x channel
    for (int v = 0; v < num_variants; ++v) {
      evaluate.Eval(info.variants[v], p.results[v], rd.data());
      for (int i = 0; i < s.size(); ++i) {
        if (s.r_mm[i] < min_radius_mm) continue;
        const int xo = p.exit[i];
        if (xo < 0) continue;
        for (int ch = 0; ch < channels; ++ch) {
          const double value = s.value[i * channels + ch];
          const double model = rd[static_cast<size_t>(i) * channels + ch];
          if (std::isnan(value)) continue;  // not a sample of this channel
          if (std::isfinite(model) && model > 0.0) est[v].Add(xo, ch, value, model);
        }
      }
    }
  });
  if (stopped()) {
    return stopped_run();
  }
  std::vector<TextureEstimator> merged = make_estimators();
  for (const std::vector<TextureEstimator>& local : partial)
    for (int v = 0; v < num_variants; ++v) merged[v].Merge(local[v]);
  std::vector<TextureMap> textures;
  for (int v = 0; v < num_variants; ++v) textures.push_back(merged[v].Finalize());
  progress.Report("texture", summary.points, summary.points, true);

  // 5. Error: logE(xi) per variant and channel with the variant's own texture.
  std::vector<std::vector<double>> log_error(
      static_cast<size_t>(num_variants) * channels,
      std::vector<double>(field.width * field.height, std::numeric_limits<double>::quiet_NaN()));
  // Terms per profile of each variant and point (0 for dipoles and points without a fit).
  std::vector<std::vector<double>> mean_terms(num_variants,
                                              std::vector<double>(field.width * field.height, 0.0));
  ForEachStoredPoint(run, lit, frames, selection, in_flight, stop, locate,
                     [&](const StoredPoint& p) {
    const PointSamples& s = p.samples;
    std::vector<double> predicted(s.size()), measured(s.size());
    std::vector<double> rd(static_cast<size_t>(s.size()) * channels);  // sample x channel
    PointEvaluator evaluate(s, channels);
    const std::vector<int32_t>& pixel = p.exit;
    for (int v = 0; v < num_variants; ++v) {
      if (p.results[v].status != PointStatus::kFitted &&
          p.results[v].status != PointStatus::kInterpolated)
        continue;
      if (info.variants[v].kind == VariantKind::kExponential) {
        double terms = 0.0;
        for (const ExpProfile& prof : p.results[v].model.profiles) terms += prof.num_terms();
        mean_terms[v][p.point] = terms / std::max<size_t>(1, p.results[v].model.profiles.size());
      }
      evaluate.Eval(info.variants[v], p.results[v], rd.data());
      for (int ch = 0; ch < channels; ++ch) {
        for (int i = 0; i < s.size(); ++i) {
          const int xo = pixel[i];
          const double rho = xo >= 0 ? textures[v].rho[xo * channels + ch] : 1.0;
          predicted[i] = rho * rd[static_cast<size_t>(i) * channels + ch];
          measured[i] = s.value[i * channels + ch];
        }
        log_error[v * channels + ch][p.point] =
            ComputeLogError(predicted.data(), measured.data(), s.size()).log_error;
      }
    }
  });
  if (stopped()) {
    return stopped_run();
  }
  // logE(xi) into every point's record; all of it is recomputed on resume until the summary is
  // written, so these updates need no done marks of their own.
  if (!run.HasSummary()) {
    int64_t updated = 0;
    for (int v = 0; v < num_variants; ++v)
      for (int p : lit) {
        const PointStatus status = run.GetPointStatus(v, p);
        if (status != PointStatus::kFitted && status != PointStatus::kInterpolated) continue;
        PointResult r = run.ReadPointResult(v, p);
        r.log_error.assign(channels, std::numeric_limits<double>::quiet_NaN());
        for (int ch = 0; ch < channels; ++ch) r.log_error[ch] = log_error[v * channels + ch][p];
        run.UpdatePointResult(v, p, r);
        if (++updated % (4 * commit_every) == 0) run.Commit();
      }
    run.Commit();
  }

  // The Table-1 summary.
  for (int v = 0; v < num_variants; ++v) {
    VariantSummary vs;
    const std::vector<PointStatus> statuses = run.ReadPointStatuses(v);
    for (int p : lit) {
      switch (statuses[p]) {
        case PointStatus::kFitted:
          ++vs.num_fitted;
          break;
        case PointStatus::kFailed:
          ++vs.num_failed;
          break;
        case PointStatus::kInterpolated:
          ++vs.num_interpolated;
          break;
        case PointStatus::kNoSamples:
          ++vs.num_no_samples;
          break;
        case PointStatus::kNotDone:
          break;
      }
    }
    for (int ch = 0; ch < channels; ++ch) {
      LogErrorSummary mean;
      for (int p : lit) mean.Add(log_error[v * channels + ch][p]);
      vs.mean_log_error.push_back(mean.mean());
    }
    double terms = 0.0;
    for (int p : lit) terms += mean_terms[v][p];
    vs.mean_num_terms = vs.num_fitted + vs.num_interpolated > 0
                            ? terms / static_cast<double>(vs.num_fitted + vs.num_interpolated)
                            : 0.0;
    if (points_timed > 0) vs.ms_per_point = 1e3 * fit_seconds[v] / points_timed;
    summary.variant_summary.push_back(vs);
  }
  // Each variant's own texture (`lucent render --variant` uses the variant's texture).
  for (int v = 0; v < num_variants; ++v)
    if (!run.HasTexture(v)) run.WriteTexture(v, textures[v]);
  if (!run.HasSummary()) run.WriteSummary(summary.variant_summary);
  run.Commit();
  progress.Report("error", summary.points, summary.points, true);
  summary.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return summary;
}

}  // namespace lucent
