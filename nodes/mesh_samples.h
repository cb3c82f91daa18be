#pragma once

// The mesh counterparts of selection, sample binning and interpolation (issue 7, Fuchs et al. 2005
// Section 5; docs/mesh.md). A mesh run's points are vertices and its frames vertex frames (N x 1,
// pixel i = vertex i); a frame's spot is its lit vertex, stored as that vertex's pixel centre
// (v + 0.5, 0.5) so the frames table reads as for planar runs.
//
//   selection   each vertex takes the frame whose laser spot is closest to it in 3D (ties to
//               the lower frame index): "for each vertex, the closest light position xi";
//   binning     the samples of a vertex are the valid values of that frame at every other vertex
//               xo: r_mm = |xo - spot| (Euclidean), theta = the direction of xo - spot in the
//               lit vertex's tangent frame (model/mesh.h), for the tangent-frame variants;
//   stability   a profile fitted with n terms that is unstable (not converged, or a fall-off
//               faster than the mesh can resolve) is fitted again with n - 1, down to 1 (the
//               paper's reduction of n); a vertex without a stable fit is left failed, and
//               the pipeline fills it from its nearest fitted mesh neighbour (interpolated).
//
// Worked example: a sphere of 642 vertices lit at every vertex: each vertex selects its own
// frame; its samples are the other vertices above 3 x noise floor, at chord distances.

#include "model/mesh.h"
#include "nodes/fit_variants.h"
#include "nodes/sample_binning.h"
#include "storage/frame.h"
#include "storage/run_file.h"

#include <cstdint>
#include <limits>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// The mesh with what every stage needs of its geometry, computed once.
struct MeshSurface {
  TriangleMesh mesh;
  std::vector<Vec3> normals;
  std::vector<double> areas;
  std::vector<TangentFrame> frames;
  std::vector<std::vector<int>> neighbours;
  double mean_edge_mm = 0.0;

  // Computes the geometry of `mesh` (which must pass Check()).
  static MeshSurface Of(TriangleMesh mesh);
  int num_vertices() const { return mesh.num_vertices(); }
};

// The spot of a frame that lights vertex v, in the vertex frame's pixel units.
inline double MeshSpotX(int vertex) { return vertex + 0.5; }
inline constexpr double kMeshSpotY = 0.5;
// The lit vertex of a frame record's spot (inverse of MeshSpotX); -1 when not finite.
int MeshSpotVertex(double spot_x_px);

// Per vertex, the frame (index) whose spot is closest in 3D; -1 for none. `usable` says per
// frame whether it may be chosen (a frame with a light that decoded); `spot_mm` is its spot.
std::vector<int32_t> SelectClosestLights(const MeshSurface& surface,
                                         const std::vector<bool>& usable,
                                         const std::vector<Vec3>& spot_mm);

// The valid samples of vertex frame `frame` lit at `lit_vertex` (spot at spot_mm): every other
// vertex whose channels are all valid as in BinSamples (finite, above noise_threshold x
// noise_floor, below saturation, within max_radius_mm). `pixel` holds the exit vertex, samples
// are ordered by direction index as BinSamples orders them (max_radius_px and pixel_pitch_mm are
// not used). Throws DataError when the frame is not num_vertices x 1 or the lit vertex is out of
// range; ConfigError when the options fail Check().
BinnedSamples BinMeshSamples(const Frame& frame,
                             const MeshSurface& surface,
                             int lit_vertex,
                             const Vec3& spot_mm,
                             const SampleBinningOptions& options);

// The stability rule of the header.
struct MeshStabilityOptions {
  // A fall-off faster than this many inverse mean edge lengths decays within a fraction of an
  // edge, between samples: the mesh cannot resolve it, the term is fitted noise.
  double max_falloff_edges = 4.0;
  // A converged fit whose logE over its own samples exceeds this (a typical deviation of e, 2.7x)
  // is unstable too: a good Eq. 9 fit stays near the noise, ~0.05-0.3.
  double max_log_error = 1.0;

  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const MeshStabilityOptions& options);

// True when a result of an exponential variant is stable by `options` on a mesh whose mean
// edge is mean_edge_mm (a dipole result: when fitted).
bool IsStableMeshFit(const VariantSpec& spec,
                     const PointResult& result,
                     double mean_edge_mm,
                     const MeshStabilityOptions& options);

// FitVariants with the reduction of n: every exponential variant whose fit is unstable is fitted
// again with one term fewer, down to one; what is still unstable is kFailed. Counts the
// reductions in counters->profiles_reduced_order and the failures in fits_failed.
std::vector<PointResult> FitMeshVariants(const PointSamples& samples,
                                         const std::vector<VariantSpec>& variants,
                                         const FitStageOptions& options,
                                         double mean_edge_mm,
                                         const MeshStabilityOptions& stability,
                                         FitStageCounters* counters,
                                         std::vector<double>* variant_seconds = nullptr);

// The fitted vertex nearest to `vertex` through the mesh (fewest edges, then shortest
// Euclidean distance, then lowest index) within max_hops edges; -1 when there is none.
// `fitted[v]` says which vertices may be copied from.
int NearestFittedVertex(const MeshSurface& surface,
                        const std::vector<bool>& fitted,
                        int vertex,
                        int max_hops);

}  // namespace lucent
