#pragma once

// Triangle meshes as PLY files (docs/mesh.md): read ascii and binary_little_endian, write binary
// little-endian, with optional 8-bit vertex colours (`lucent render` writes the relit object so).
//
//   ply / format binary_little_endian 1.0
//   element vertex N: property float x, y, z [, uchar red, green, blue]
//   element face F:   property list uchar int vertex_indices
//
// Reading accepts float or double x y z, any other vertex properties (skipped, or red/green/blue
// kept as colours), list counts of uchar/ushort/int/uint and indices of int/uint; polygons with
// more than three corners are split into a fan. Everything else is a DataError naming the file
// and what is wrong ("mesh.ply: line 3: unsupported format 'binary_big_endian'",
// "mesh.ply: face 12: vertex index 900 out of range (800 vertices)", "mesh.ply: truncated").

#include "model/mesh.h"

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace lucent {

// A mesh as read from a PLY file, with its vertex colours when the file has them.
struct PlyMesh {
  TriangleMesh mesh;
  // One RGB triple per vertex, or empty.
  std::vector<std::array<uint8_t, 3>> colours;
};

// Reads a PLY file; throws DataError on any problem (the mesh must also pass Check()).
PlyMesh ReadPly(const std::string& path);

// Writes a binary little-endian PLY (float positions) through a temporary file renamed into
// place; `colours` is empty or one triple per vertex (std::invalid_argument otherwise). Throws
// DataError when it cannot write.
void WritePly(const std::string& path,
              const TriangleMesh& mesh,
              const std::vector<std::array<uint8_t, 3>>& colours = {});

}  // namespace lucent
