#pragma once

// `lucent render` for a mesh run (docs/mesh.md "Render and report"): the object relit by a point
// light as a picture (`--light X,Y,Z[,POWER] --out IMG.exr`, or per-vertex colours with
// `--out OBJ.ply`), a list of point lights as truth/relight.csv (`--relight LIST.csv --out DIR`:
// DIR/NNNN.exr vertex frames, DIR/NNNN_image.exr pictures, DIR/NNNN.ply coloured meshes) and
// held-out laser positions (`--spots heldout.csv --out DIR`: DIR/NNNN.exr vertex frames). Every
// result is computed before the first file is written, and each file is written through a
// temporary name.

#include "apps/render_command.h"
#include "storage/run_file.h"

namespace lucent {

// Renders a mesh run with options that passed Check(); returns the exit status of SPEC.md §3.
// --spot, --diffuse and --pattern are usage errors here. Throws DataError for bad data.
int RunMeshRender(const RenderArgs& args, const RunFile& run);

// True when an option that only a mesh run understands was given (--light, --relight, --view,
// and --up, --fov, --size away from their defaults); `option` names the first.
bool HasMeshOnlyOption(const RenderArgs& args, std::string* option);

}  // namespace lucent
