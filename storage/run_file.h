#pragma once

// The HDF5 run file of `lucent fit` (issue 4): the single source of truth of a run. It holds the
// identity of the run (sweep and config fingerprints), the field, the frames table, the per-pixel
// selection, the samples of every lit point, the fitted model and the texture of every variant, the
// counters and the summary, plus what is done, so that an interrupted run can be resumed and ends
// bit-identical to an uninterrupted one. The layout is documented in docs/run-file.md.
//
// Crash consistency (kill -9 at any moment): the file is written in SWMR mode and every change
// belongs to a numbered commit. Commit() flushes the data, then writes the commit's progress
// record (double-buffered, checksummed), then flushes again; a done mark therefore never points at
// lost data. Resume() clears the status flag a killed SWMR writer leaves, rolls back whatever was
// written after the last complete commit (frame rows, sample rows, per-point entries) and
// continues from there. Compressed sample chunks are written whole and exactly once (each point's
// rows start on a chunk boundary), and the in-place tables are unfiltered, so a torn write never
// damages committed bytes.
//
// HDF5 stays behind this header. Debian's HDF5 is thread-safe with one global lock: a RunFile is
// for ONE writer thread (give it a node of its own); it is not safe to call from several threads.
//
// Worked example: Create(path, info) -> AppendFrame(0..k) -> Commit() -> kill -9 -> Resume(path,
// info) reports NumFramesDone() == k + 1 and every uncommitted row is gone.

#include "model/dipole.h"
#include "model/exp_fitter.h"
#include "model/exp_profile.h"
#include "model/mesh.h"
#include "model/texture.h"
#include "storage/errors.h"

#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// The format tag stored in the root attribute "format".
// lucent-run/3: every channel has its own samples (a sample value is NaN where the pixel is not
// a sample of that channel; lucent-run/2 kept a pixel only when every channel was valid).
// lucent-run/2: one texture per variant (lucent-run/1 had one texture, the best variant's).
inline constexpr const char* kRunFileFormat = "lucent-run/3";
// The longest frame name the frames table stores (bytes).
inline constexpr int kMaxFrameNameBytes = 127;
// The longest reason the frames table stores for a skipped frame (bytes; longer ones are cut).
inline constexpr int kMaxFrameReasonBytes = 159;
// The longest variant or counter name (bytes).
inline constexpr int kMaxRunNameBytes = 63;
// The most variants a run file holds (each texture has a done bit in the progress record).
inline constexpr int kMaxRunVariants = 48;

// What a model variant fits; fixes the shape of its parameter records.
enum class VariantKind : int8_t {
  kExponential = 0,  // Eq. 1, 3 or 5: a PointModel per point.
  kDipole = 1,       // one dipole (Medium + log scale) per channel and point.
};

std::ostream& operator<<(std::ostream& os, VariantKind kind);

// One model variant of the run, e.g. {"aniso8_shared", kExponential, 8, true, 3}.
struct VariantSpec {
  // Name of the variant, used as its group name ("iso_n3", "aniso8_shared", "dipole").
  std::string name;
  // Exponential sum or dipole.
  VariantKind kind = VariantKind::kExponential;
  // Direction segments L (1 = isotropic); 1 for dipoles.
  int num_segments = 1;
  // Eq. 5: one set of profiles for all channels (exponential variants only).
  bool shared_falloff = false;
  // Room for this many terms per profile (1..kMaxTerms).
  int max_terms = kMaxTerms;
};

std::ostream& operator<<(std::ostream& os, const VariantSpec& spec);

// The geometry of a mesh run (docs/mesh.md): the mesh whose vertices are the run's points
// (field N x 1, point id = vertex index) and where the laser hit in each frame.
struct MeshRunGeometry {
  TriangleMesh mesh;
  // Per frame of the sweep's sorted list: the lit vertex, -1 for a frame that lights.csv omits.
  std::vector<int32_t> frame_vertex;
  // Per frame: the laser spot in mm (NaN for a frame without a light).
  std::vector<Vec3> frame_position_mm;
};

bool operator==(const MeshRunGeometry& a, const MeshRunGeometry& b);
std::ostream& operator<<(std::ostream& os, const MeshRunGeometry& geometry);

// Everything fixed when a run starts; stored before SWMR begins and never changed.
struct RunInfo {
  // Computed by the caller from the manifest, frame names and sizes; compared on resume.
  std::string sweep_fingerprint;
  // The fit config's canonical text; compared on resume.
  std::string config_fingerprint;
  // Field size in pixels; point id = y * width + x.
  int width = 0;
  int height = 0;
  // Channel names as in the EXR files ("R", "G", "B" or "Y").
  std::vector<std::string> channels;
  // Size of one camera pixel on the sample surface in mm (1 for a mesh run, where it is unused).
  double pixel_pitch_mm = 0.0;
  // Mesh runs: the geometry (its vertex count is the width, the height 1); none for planar runs.
  std::optional<MeshRunGeometry> mesh;
  // Camera noise floor in frame units (from the manifest or estimated before Create).
  double noise_floor = 0.0;
  // Values at or above this are unusable; infinity when the sweep has none.
  double saturation = std::numeric_limits<double>::infinity();
  // The model variants whose results the file holds.
  std::vector<VariantSpec> variants;
  // Names of the counters kept in the progress record (frames_read, frames_no_spot, ...).
  std::vector<std::string> counter_names;

  int num_channels() const { return static_cast<int>(channels.size()); }
  int num_points() const { return width * height; }
  // True when sizes, channels, names and variants are in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const RunInfo& info);

// How the file is written.
struct RunFileOptions {
  // Rows per chunk of /samples/rows; each point's rows start on a chunk boundary.
  int sample_chunk_rows = 1024;
  // Deflate level 1..9 of the sample rows (after byte shuffle); 1 is the fastest and within
  // 2 % of 9 in size on noisy samples (docs/run-file.md).
  int deflate_level = 1;
  // Create() may replace an existing file that is not a Lucent run file (never by default).
  bool overwrite_foreign = false;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const RunFileOptions& options);

// Outcome of spot detection for one frame (the code stored in the frames table). Whether a
// frame with a spot was used or superseded follows from the selection.
enum class FrameStatus : int8_t {
  kSpot = 0,           // a spot was found.
  kNoSpot = 1,         // no spot (laser off, occluded).
  kMultipleSpots = 2,  // more than one spot.
  // A saturated blob too large to locate, or one that the edge cuts and its rim does not place.
  kSaturatedBlob = 3,
  kUnreadable = 4,     // the EXR could not be decoded.
  kBadData = 5,        // wrong channels, data window, or non-finite pixels.
  kOutside = 6,        // the spot's centre lies outside the field (only its glow is in it).
};

// "spot", "no_spot", "multiple_spots", "saturated_blob", "unreadable", "bad_data", "outside".
const char* ToString(FrameStatus status);
std::ostream& operator<<(std::ostream& os, FrameStatus status);

// One row of the frames table.
struct FrameRecord {
  // Position of the frame in the sweep's sorted frame list.
  int32_t index = 0;
  // Name as in the manifest (at most kMaxFrameNameBytes bytes).
  std::string name;
  // What detection found.
  FrameStatus status = FrameStatus::kSpot;
  // Sub-pixel spot position in pixel units (SPEC.md §1); NaN without a spot; for kOutside the
  // fitted centre, beyond the frame, or by its edge where the spot there lacked the beam's
  // reflection (nodes/spot_detector.h, step 6, when on).
  double spot_x_px = std::numeric_limits<double>::quiet_NaN();
  double spot_y_px = std::numeric_limits<double>::quiet_NaN();
  // Detection quality figure (larger is better); NaN without a spot (kept for kOutside).
  double quality = std::numeric_limits<double>::quiet_NaN();
  // Why the frame was skipped, in words ("missing channel 'B' (has R, G)"); empty with a spot.
  // Stored cut to kMaxFrameReasonBytes.
  std::string reason;
};

bool operator==(const FrameRecord& a, const FrameRecord& b);
std::ostream& operator<<(std::ostream& os, const FrameRecord& record);

// Where a point's sample rows lie in /samples/rows.
struct SampleRange {
  // First row (a multiple of sample_chunk_rows).
  int64_t first_row = -1;
  // Number of rows (0 for a point without valid samples).
  int64_t count = 0;
};

std::ostream& operator<<(std::ostream& os, const SampleRange& range);

// State of one point of one variant.
enum class PointStatus : int8_t {
  kNotDone = 0,       // nothing recorded (yet).
  kFitted = 1,        // fitted and converged.
  kFailed = 2,        // the fit failed and was not interpolated.
  kInterpolated = 3,  // the fit failed; parameters interpolated from neighbours.
  kNoSamples = 4,     // the point has no valid samples.
};

// "not_done", "fitted", "failed", "interpolated", "no_samples".
const char* ToString(PointStatus status);
std::ostream& operator<<(std::ostream& os, PointStatus status);

// The dipole of one channel of one point: the fitted medium and the free log scale.
struct DipoleParams {
  // sigma_s (= the fitted sigma_s', g = 0), sigma_a, eta.
  Medium medium{0.0, 0.0, 0.0, 1.3};
  // Samples ~ exp(log_scale) Rd(r).
  double log_scale = 0.0;
};

// What a variant recorded for one point.
struct PointResult {
  // Fitted, failed, interpolated or without samples.
  PointStatus status = PointStatus::kNotDone;
  // Exponential variants: the model (num_segments, shared_falloff as the variant says).
  PointModel model;
  // Dipole variants: one entry per channel.
  std::vector<DipoleParams> dipole;
  // logE(xi) per channel (SPEC.md §4); NaN when not measured.
  std::vector<double> log_error;
};

bool operator==(const PointResult& a, const PointResult& b);
std::ostream& operator<<(std::ostream& os, const PointResult& result);

// The Table-1 line of one variant.
struct VariantSummary {
  // Points per outcome.
  int64_t num_fitted = 0;
  int64_t num_failed = 0;
  int64_t num_interpolated = 0;
  int64_t num_no_samples = 0;
  // Mean logE over the points, per channel.
  std::vector<double> mean_log_error;
  // Mean number of terms per profile.
  double mean_num_terms = 0.0;
  // Fitting time per point in ms (informative; not compared on resume).
  double ms_per_point = 0.0;
};

bool operator==(const VariantSummary& a, const VariantSummary& b);
std::ostream& operator<<(std::ostream& os, const VariantSummary& summary);

// The open run file. Move-only; closes (with a final flush, no commit) on destruction.
class RunFile {
 public:
  // Starts a new run at `path`. An existing Lucent run file there is replaced; any other file is
  // refused with a DataError unless options.overwrite_foreign. The skeleton (every dataset and
  // attribute) is built in "PATH.partial" and renamed into place, so a crash during creation
  // never leaves a half-made PATH. Throws ConfigError when info or options fail Check().
  static RunFile Create(const std::string& path,
                        const RunInfo& info,
                        const RunFileOptions& options = {});
  // Reopens an interrupted run for writing: refuses (DataError) a missing file, a file that is
  // not HDF5 or not ours, a truncated or corrupt file, and one whose sweep or config fingerprint,
  // field, channels, variants or counters differ from `info`. Rolls back everything after the
  // last complete commit.
  static RunFile Resume(const std::string& path, const RunInfo& info);
  // Opens a run file for reading only (render, report, export); DataError as for Resume.
  static RunFile OpenReadOnly(const std::string& path);

  RunFile(RunFile&&) noexcept;
  RunFile& operator=(RunFile&&) noexcept;
  ~RunFile();

  // What the file was created with (variants, counters, field).
  const RunInfo& info() const;
  const std::string& path() const;
  // Number of complete commits so far (0 right after Create).
  int64_t commit_count() const;

  // --- frames ---
  // Appends one row; frames must come in index order (record.index == NumFrames()), else
  // std::invalid_argument. DataError when the name is longer than kMaxFrameNameBytes.
  void AppendFrame(const FrameRecord& record);
  // Rows written (committed or not).
  int64_t NumFrames() const;
  // Rows committed: detection is done for frames 0 .. NumFramesDone() - 1.
  int64_t NumFramesDone() const;
  // All rows written so far.
  std::vector<FrameRecord> ReadFrames() const;

  // --- selection (winning frame per pixel, -1 for none), written once ---
  void WriteSelection(const std::vector<int32_t>& frame_per_pixel);
  bool HasSelection() const;
  std::vector<int32_t> ReadSelection() const;

  // --- samples ---
  // Stores the samples of one point (values are rounded to float32 as RoundToStored does; NaN,
  // "not a sample of this channel", is stored as NaN).
  // Each point is written once (std::logic_error otherwise); a point id out of range or samples
  // with another channel count are std::invalid_argument.
  void WritePointSamples(int point, const PointSamples& samples);
  // Whether the point's samples are stored (committed or written in this session).
  bool HasSamples(int point) const;
  // Rows of the point; first_row == -1 when not stored.
  SampleRange GetSampleRange(int point) const;
  // The point's samples as stored (float32 values widened to double).
  PointSamples ReadPointSamples(int point) const;
  // Rounds r_mm, theta and value to float32, exactly as stored: fit from rounded samples so an
  // uninterrupted and a resumed run see the same numbers.
  static void RoundToStored(PointSamples* samples);
  // Rows in /samples/rows, padding included.
  int64_t NumSampleRows() const;

  // --- fitted models ---
  // Index of a variant by name; -1 when the file has none of that name.
  int VariantIndex(const std::string& name) const;
  // Records one point's result; each (variant, point) once (std::logic_error otherwise); the
  // result's shape must match the variant (std::invalid_argument otherwise).
  void WritePointResult(int variant, int point, const PointResult& result);
  // Replaces what a (variant, point) holds: a failed fit's interpolated parameters, or the
  // logE filled in once the texture is known (std::logic_error when nothing is recorded). Safe
  // against kills: until the next Commit() the point counts as not done, so a resumed run redoes
  // it (every stage is deterministic, so it ends the same).
  void UpdatePointResult(int variant, int point, const PointResult& result);
  // kNotDone when nothing is recorded.
  PointStatus GetPointStatus(int variant, int point) const;
  // Statuses of every point of a variant (one read).
  std::vector<PointStatus> ReadPointStatuses(int variant) const;
  PointResult ReadPointResult(int variant, int point) const;

  // --- textures (Eq. 6), one per variant (computed with that variant's models), each written
  // once. A variant index out of range is std::invalid_argument; a second write of the same
  // variant's texture std::logic_error; a map of another size std::invalid_argument. ---
  void WriteTexture(int variant, const TextureMap& texture);
  bool HasTexture(int variant) const;
  // True when every variant's texture is written (true for a run without variants).
  bool HasTexture() const;
  // The variant's texture; all ones with zero counts while it is not written.
  TextureMap ReadTexture(int variant) const;
  // ReadTexture(v) for every variant, in the order of info().variants.
  std::vector<TextureMap> ReadTextures() const;

  // True for a mesh run (info().mesh holds its geometry, stored with the skeleton).
  bool IsMeshRun() const { return info().mesh.has_value(); }

  // --- counters (stored in each commit's progress record) and the summary ---
  // Sets a counter by name (std::invalid_argument for an unknown name); stored at Commit().
  void SetCounter(const std::string& name, int64_t value);
  int64_t GetCounter(const std::string& name) const;
  // One summary per variant, in the order of info().variants; written once.
  void WriteSummary(const std::vector<VariantSummary>& summary);
  bool HasSummary() const;
  std::vector<VariantSummary> ReadSummary() const;

  // Makes everything written so far durable against a process kill: flush data, write the
  // progress record, flush again.
  void Commit();

  // The implementation (run_file.cc).
  struct Impl;

 private:
  explicit RunFile(std::unique_ptr<Impl> impl);
  void WritePointRecord(int variant, int point, const PointResult& result, bool state_first);
  std::unique_ptr<Impl> impl_;
};

}  // namespace lucent
