#pragma once

// The manifest of a sweep directory, SWEEP/sweep.yaml (SPEC.md §2):
//
//   format: lucent-sweep/1
//   pixel_pitch_mm: 0.1          # size of one camera pixel on the sample, > 0
//   channels: [R, G, B]          # 1-3 distinct EXR channel names
//   frames: frames/*.exr         # a glob (sorted by name) or an explicit list,
//                                # relative to sweep.yaml
//   noise_floor: 0.002           # optional, >= 0, in frame units
//   saturation: 60000            # optional, > 0 (and above noise_floor), in frame units
//   data_window: [0, 0, 31, 31]  # optional: the frames' OpenEXR data window [x_min, y_min,
//                                # x_max, y_max] (inclusive); without it the window most frames
//                                # share; frames of another window are skipped
//
// Every problem with the manifest is a DataError (exit status 1), unknown keys and mistyped values
// included: the manifest is part of the sweep's data, not a configuration the user passes to a
// command, so a malformed one is "the data was bad" in SPEC.md §3's reading (storage/errors.h
// lists it so). The message names the file and the key:
//   "SWEEP/sweep.yaml: key 'channels': 4 channels given, at most 3 are allowed"
//   "SWEEP/sweep.yaml: key 'frames': 'frames/*.exr' matches no file"

#include <optional>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// The only format string this version reads and writes.
inline constexpr char kSweepFormat[] = "lucent-sweep/1";

// What a sweep's frames are: camera images of a flat sample (SPEC.md §2), or vertex frames of a
// mesh (docs/mesh.md: `kind: mesh` with `mesh` and `lights`, and no `pixel_pitch_mm`).
enum class SweepKind { kPlanar, kMesh };

// "planar" or "mesh".
const char* ToString(SweepKind kind);

// What sweep.yaml says, with the frame list resolved to paths.
struct SweepManifest {
  // The format string; kSweepFormat.
  std::string format = kSweepFormat;
  // Planar (the default when the key is absent) or mesh.
  SweepKind kind = SweepKind::kPlanar;
  // Size of one camera pixel on the sample surface in mm (planar sweeps only; 0 for a mesh).
  double pixel_pitch_mm = 0.0;
  // Mesh sweeps: the `mesh` and `lights` entries as written (relative to sweep.yaml) and their
  // paths (sweep_dir joined with them; the files must exist). Empty for planar sweeps.
  std::string mesh;
  std::string lights;
  std::string mesh_path;
  std::string lights_path;
  // The EXR channels to use, 1-3 distinct names, e.g. {"R", "G", "B"}.
  std::vector<std::string> channels;
  // The `frames` glob as written, relative to sweep.yaml; empty when the file lists the frames.
  std::string frames_glob;
  // Paths of the frames: sweep_dir joined with each match of the glob (sorted by name) or with
  // each listed entry (in the listed order).
  std::vector<std::string> frames;
  // Camera noise floor in frame units, when the manifest gives it.
  std::optional<double> noise_floor;
  // Values at or above it are unusable, when the manifest gives it.
  std::optional<double> saturation;
  // The frames' data window [x_min, y_min, x_max, y_max] (inclusive, OpenEXR's), when the
  // manifest declares it.
  std::optional<std::vector<int>> data_window;
};

std::ostream& operator<<(std::ostream& os, const SweepManifest& manifest);

// Path of the manifest in a sweep directory: sweep_dir/sweep.yaml.
std::string SweepManifestPath(const std::string& sweep_dir);

// Reads and checks sweep_dir/sweep.yaml and resolves its frames (which must exist); throws
// DataError naming the file and the key on any problem, unknown keys included.
SweepManifest LoadSweepManifest(const std::string& sweep_dir);

// Writes sweep_dir/sweep.yaml (through a temporary file renamed into place). `frames` is written
// as the glob when frames_glob is set, otherwise as the list of manifest.frames relative to
// sweep_dir. Throws DataError when it cannot write, std::invalid_argument when the manifest would
// not load again (no channels, pitch <= 0, ...).
void WriteSweepManifest(const std::string& sweep_dir, const SweepManifest& manifest);

}  // namespace lucent
