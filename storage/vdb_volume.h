#pragma once

// Narrow .vdb reading and writing for the synthetic volumes (synth/volume.h): named float grids
// exchanged as dense arrays, so that OpenVDB's headers stay inside storage/vdb_volume.cc (a TU
// with OpenVDB costs ~25 s and 800 MB to compile).
//
// In the file each grid is an openvdb::FloatGrid with a linear transform of voxel_mm whose voxel
// (i, j, k) has its centre at origin_mm + (i + 0.5, j + 0.5, k + 0.5) * voxel_mm; voxels equal to
// the background are left inactive (a homogeneous volume is a grid with no active voxels). The
// dense size is kept as grid metadata (lucent_nx, lucent_ny, lucent_nz); a grid without it (a
// user's file) is read over its active voxels' bounding box.

#include <array>
#include <cstddef>
#include <functional>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// One float grid as a dense array in mm coordinates.
struct DenseGrid {
  // Grid name in the file ("sigma_s_R", "g", ...).
  std::string name;
  // Voxels along x, y and z; all 0 for a constant grid (background only).
  int nx = 0;
  int ny = 0;
  int nz = 0;
  // Edge of one voxel in mm.
  double voxel_mm = 1.0;
  // Minimum corner of voxel (0, 0, 0) in mm.
  std::array<double, 3> origin_mm = {0.0, 0.0, 0.0};
  // Value outside the dense block (and of inactive voxels in the file).
  float background = 0.0f;
  // nx * ny * nz values, x fastest: values[(k * ny + j) * nx + i].
  std::vector<float> values;

  size_t index(int i, int j, int k) const {
    return (static_cast<size_t>(k) * ny + j) * static_cast<size_t>(nx) + i;
  }
};

std::ostream& operator<<(std::ostream& os, const DenseGrid& grid);

// Writes the grids make_grid(0) .. make_grid(count - 1) into one .vdb file (replacing it), each
// made, turned into a sparse grid and dropped before the next is made (one dense grid in memory
// at a time); throws DataError "PATH: WHAT" on failure.
void WriteVdbGrids(const std::string& path,
                   int count,
                   const std::function<DenseGrid(int)>& make_grid);

// Reads every float grid of a .vdb file; throws DataError "PATH: WHAT" when it cannot be read,
// is not a .vdb or holds a grid that is not a float grid.
std::vector<DenseGrid> ReadVdbGrids(const std::string& path);

// The names of the grids in a .vdb file without reading the voxels (a cheap check before any
// work); throws DataError "PATH: WHAT" when the file cannot be opened as a .vdb.
std::vector<std::string> VdbGridNames(const std::string& path);

}  // namespace lucent
