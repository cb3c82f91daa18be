#pragma once

// The inside of a Volume (synth/volume.h): the dense voxel grids that the generators of
// synth/volume.cc fill and that synth/transport.cc samples. Only those two files include it
// (and synth/volume_test.cc, which checks ColumnOpticalDepth).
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
  // generators), else empty: half the footprint again, which the walk prefers. Once built,
  // only one of the two is kept (`index` is emptied when `index8` holds the entries).
  std::vector<uint8_t> index8;
  // Bricks along x and y.
  int bricks_x = 1, bricks_y = 1;
  // Per brick: the palette entry of all its 64 voxels when they are alike, else kMixedBrick.
  // Most bricks of a generated volume are uniform, and this table (2 bytes per 64 voxels) stays
  // in L1 or L2, so most lookups never touch `index` (OpenVDB's tiles, by hand).
  std::vector<uint16_t> brick_entry;
  static constexpr uint16_t kMixedBrick = 0xFFFF;
  // Per brick, per voxel column of its 4 x 4 (Column) and per channel: the optical depth from
  // the brick's top to the surface z = 0 (sum of sigma_t times length over the voxels above
  // it), so that the vertical transmittance of a next-event estimate crosses one brick at most
  // voxel by voxel: depth_above[(brick * 16 + Column(i, j)) * channels + c]. Empty when
  // homogeneous. 4 bytes per voxel and channel / 4 (a quarter of the float grids).
  std::vector<float> depth_above;
  // Per brick: 1 when it and every brick above it are uniform with the same entry (the column
  // up to the surface is one medium: depth sigma_t |z|, no table to read), else 0.
  std::vector<uint8_t> uniform_above;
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
  // The column (i, j) of a voxel inside its brick, 0..15.
  static size_t Column(int i, int j) { return static_cast<size_t>(((j & 3) << 2) | (i & 3)); }
  // Size of `index` for the grid.
  size_t IndexSize() const {
    return static_cast<size_t>(bricks_x) * bricks_y * ((nz + 3) / 4) * 64;
  }
  // The properties of channel c at offset o of `index`.
  const Voxel& At(size_t o, int c) const {
    return palette[(index8.empty() ? index[o] : index8[o]) * channels + c];
  }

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
  // The optical depth of channel c (the integral of sigma_t) along the vertical at (x, y) in mm
  // between z0 and z1 (either above the other, both <= 0), for a next-event transmittance
  // exp(-depth). The grid is piecewise constant (nearest voxel, the outermost ones repeating),
  // so the sum over the voxels crossed of sigma_t times the length inside is exact: no random
  // numbers, no variance. A uniform brick is crossed in one step, and up to the surface (z1 = 0)
  // the bricks above the start's are one step more (depth_above); *steps counts the bricks and
  // voxels visited. Not for a homogeneous volume (no table; its depth is sigma_t |z1 - z0|).
  template <typename IndexT>
  double ColumnOpticalDepth(const IndexT* voxel_index,
                            int c,
                            double x,
                            double y,
                            double z0,
                            double z1,
                            uint64_t* steps) const {
    const double lo = std::min(z0, z1), hi = std::max(z0, z1);
    int i, j, k, k_hi;
    Cell(x, y, lo, &i, &j, &k);
    const bool to_surface = hi >= 0.0;
    if (to_surface) {
      // The start's brick, then the table.
      k_hi = std::min(k | 3, nz - 1);
    } else {
      int i1, j1;
      Cell(x, y, hi, &i1, &j1, &k_hi);
    }
    const size_t column = static_cast<size_t>(j >> 2) * bricks_x + static_cast<size_t>(i >> 2);
    const size_t in_brick = Column(i, j);
    const size_t layer = static_cast<size_t>(bricks_x) * bricks_y;
    const double z_grid = origin_mm[2];
    // The lower end of voxel kk's slice of the path (the lowest voxel also covers everything
    // below the grid), and the upper end (the highest, everything above).
    auto floor_of = [&](int kk) { return kk == 0 ? lo : std::max(lo, z_grid + kk * voxel_mm); };
    auto ceiling_of = [&](int kk) {
      return kk == nz - 1 ? hi : std::min(hi, z_grid + (kk + 1) * voxel_mm);
    };
    double depth = 0.0;
    if (to_surface) {
      ++*steps;
      const size_t brick = static_cast<size_t>(k >> 2) * layer + column;
      if (uniform_above[brick]) return palette[brick_entry[brick] * channels + c].sigma_t * -lo;
      depth = depth_above[((static_cast<size_t>(k >> 2) * layer + column) * 16 + in_brick) *
                              channels +
                          c];
    }
    while (k <= k_hi) {
      const size_t brick = static_cast<size_t>(k >> 2) * layer + column;
      const uint16_t e = brick_entry[brick];
      ++*steps;
      if (e != kMixedBrick) {
        const int last = std::min(k | 3, k_hi);
        depth += palette[e * channels + c].sigma_t * (ceiling_of(last) - floor_of(k));
        k = last + 1;
      } else {
        const size_t o = brick * 64 + (static_cast<size_t>(k & 3) << 4 | in_brick);
        depth += palette[voxel_index[o] * channels + c].sigma_t * (ceiling_of(k) - floor_of(k));
        ++k;
      }
    }
    return depth;
  }
};

}  // namespace lucent
