#pragma once

// The inside of a Volume (synth/volume.h): the dense voxel grids that the generators of
// synth/volume.cc fill and that synth/transport.cc samples. Only those two files include it.
// A dense copy rather than OpenVDB ValueAccessors: the walk looks a voxel up at every tentative
// collision, and a random lookup here costs ~9 ns of CPU where a ValueAccessor costs ~85 ns and
// a trilinear GridSampler ~87 ns (transport_benchmark lookup/, on the veins grid, loaded 2-core
// machine); OpenVDB is used for the files only (storage/vdb_volume.h).

#include "synth/volume.h"

#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

namespace lucent {

// The properties of one voxel for one channel, packed for the walk's cache.
struct Voxel {
  // Extinction sigma_t in 1/mm.
  float sigma_t = 0.0f;
  // Single-scattering albedo sigma_s / sigma_t.
  float albedo = 0.0f;
  // Henyey-Greenstein mean cosine.
  float g = 0.0f;
  // Padding to 16 bytes.
  float unused = 0.0f;
};

struct Volume::Impl {
  // The options it was built from.
  VolumeOptions options;
  // Number of channels (1 or 3).
  int channels = 1;
  // Voxels along x, y, z (1 x 1 x 1 when homogeneous).
  int nx = 1, ny = 1, nz = 1;
  // Edge of a voxel in mm, and its inverse.
  double voxel_mm = 1.0;
  double inv_voxel = 1.0;
  // Minimum corner of the grid in mm (z = -depth).
  std::array<double, 3> origin_mm = {0.0, 0.0, 0.0};
  // True when every voxel is alike.
  bool homogeneous = true;
  // The distinct voxels: entry p of channel c is palette[p * channels + c].
  std::vector<Voxel> palette;
  // Palette entry of each voxel, stored in bricks of 4 x 4 x 4 voxels (Offset), so that the
  // few voxels a walk visits between two collisions share a cache line or two. 2 bytes a voxel
  // instead of 16 per channel keep a 128 x 128 x 40 grid in 1.3 MB: random lookups into the
  // 31 MB of plain per-channel voxels cost ~45 ns each (measured before this layout).
  std::vector<uint16_t> index;
  // The same as bytes when the palette has at most 256 entries (always for the procedural
  // generators), else empty: half the footprint again, which the walk prefers.
  std::vector<uint8_t> index8;
  // Bricks along x and y.
  int bricks_x = 1, bricks_y = 1;
  // Per brick: the palette entry of all its 64 voxels when they are alike, else kMixedBrick.
  // Most bricks of a generated volume are uniform, and this table (2 bytes per 64 voxels) stays
  // in L1 or L2, so most lookups never touch `index` (OpenVDB's tiles, by hand).
  std::vector<uint16_t> brick_entry;
  static constexpr uint16_t kMixedBrick = 0xFFFF;
  // Per channel: the largest sigma_t and the smallest sigma_tr anywhere.
  std::vector<double> max_sigma_t;
  std::vector<double> min_sigma_tr;

  // Where voxel (i, j, k) sits in `index`.
  size_t Offset(int i, int j, int k) const {
    const size_t brick =
        (static_cast<size_t>(k >> 2) * bricks_y + static_cast<size_t>(j >> 2)) * bricks_x +
        static_cast<size_t>(i >> 2);
    return brick * 64 + static_cast<size_t>(((k & 3) << 4) | ((j & 3) << 2) | (i & 3));
  }
  // Size of `index` for the grid.
  size_t IndexSize() const {
    return static_cast<size_t>(bricks_x) * bricks_y * ((nz + 3) / 4) * 64;
  }
  // The properties of channel c at offset o of `index`.
  const Voxel& At(size_t o, int c) const { return palette[index[o] * channels + c]; }

  // The voxel (i, j, k) containing (x, y, z) in mm, clamped to the grid.
  void Cell(double x, double y, double z, int* i, int* j, int* k) const {
    auto cell = [](double v, int n) {
      v = v > 0.0 ? v : 0.0;
      v = v < n ? v : n - 1.0;
      return static_cast<int>(v);
    };
    *i = cell((x - origin_mm[0]) * inv_voxel, nx);
    *j = cell((y - origin_mm[1]) * inv_voxel, ny);
    *k = cell((z - origin_mm[2]) * inv_voxel, nz);
  }
  // The offset in `index` of the voxel containing (x, y, z) in mm, clamped to the grid.
  size_t Index(double x, double y, double z) const {
    int i, j, k;
    Cell(x, y, z, &i, &j, &k);
    return Offset(i, j, k);
  }
  // The palette entry at (x, y, z) in mm through the brick table; IndexT is the element type of
  // `index` or `index8`, whichever `voxel_index` points to.
  template <typename IndexT>
  size_t Entry(double x, double y, double z, const IndexT* voxel_index) const {
    int i, j, k;
    Cell(x, y, z, &i, &j, &k);
    const size_t brick =
        (static_cast<size_t>(k >> 2) * bricks_y + static_cast<size_t>(j >> 2)) * bricks_x +
        static_cast<size_t>(i >> 2);
    const uint16_t e = brick_entry[brick];
    if (e != kMixedBrick) return e;
    return voxel_index[brick * 64 + static_cast<size_t>(((k & 3) << 4) | ((j & 3) << 2) | (i & 3))];
  }
};

}  // namespace lucent
