#pragma once

// A model-based mesh sweep for the tests of the mesh pipeline (docs/mesh.md's layout), without
// Monte Carlo: the vertex frame of a laser at vertex i is
//   s_i(xo) = rho(xo) (1, s_g, s_b) Rd(|xo - xi|),   Rd(r) = sum_k c_k exp(-d_k r),
// on an IcoSphere, with an optional stretch of Rd along the x axis of the lit vertex's tangent
// frame (an anisotropic medium as the tangent-frame variants see it), read noise and a hot lit
// vertex (the first-surface reflection). Known truth: the profile, the scales and rho.

#include "model/exp_profile.h"
#include "model/mesh.h"

#include <cstdint>
#include <string>
#include <vector>

namespace lucent {

struct TestMeshSweepOptions {
  double radius_mm = 5.0;
  int subdivisions = 3;
  // Rd(r) of every vertex.
  ExpProfile profile{{1.0, 0.2}, {2.5, 0.8}};
  // Channel names and the scale of each relative to the first (Eq. 9).
  std::vector<std::string> channels{"R", "G", "B"};
  std::vector<double> channel_scale{1.0, 0.8, 0.5};
  // rho(xo) = 1 + texture_amplitude sin(x / 1.5 mm) (a stripe pattern over the sphere).
  double texture_amplitude = 0.3;
  // Distances along the lit vertex's tangent are multiplied by this (1 = isotropic).
  double stretch = 1.0;
  // Gaussian read noise (frame units) and the noise_floor written to sweep.yaml.
  double read_noise = 1e-5;
  // The lit vertex's value is this times its Rd(0) (the reflection the fit must skip).
  double lit_vertex_gain = 50.0;
  // Every heldout_stride-th vertex is held out (truth/heldout, noise-free); 0 = none.
  int heldout_stride = 20;
  uint64_t seed = 1;
};

// rho of the fixture at a position.
double TestMeshTexture(const TestMeshSweepOptions& options, const Vec3& position_mm);

// The noise-free value at xo of a laser at vertex `lit` for channel ch (lit vertex included).
double TestMeshValue(const TestMeshSweepOptions& options,
                     const TriangleMesh& mesh,
                     const std::vector<TangentFrame>& frames,
                     int lit,
                     int xo,
                     int ch);

// Writes the sweep directory (mesh.ply, lights.csv, sweep.yaml, frames/, truth/heldout*) and
// returns the mesh.
TriangleMesh WriteTestMeshSweep(const std::string& dir, const TestMeshSweepOptions& options);

}  // namespace lucent
