#pragma once

// Rendering a fitted mesh run (issue 7, docs/mesh.md "Render and report"): the object relit by a
// point light, the predicted vertex frame of a held-out laser position and its error against the
// truth, a small rasteriser that turns per-vertex values into a picture, and 8-bit vertex colours
// for PLY. Pure functions of a TriangleMesh and a FittedField (nodes/predict.h, loaded from a mesh
// run whose field is N x 1, point id = vertex index); no run file inside.
//
//   relight   out(xo) = rho(xo) sum_i E_i A_i Rd_i(|xo - x_i|)         (docs/mesh.md, model/mesh.h)
//   held-out  s_h(xo) = rho(xo) Rd_h(|xo - x_h|)                       (laser of unit power at h)
//
// E_i A_i is PointLightPower (shadowed, cosine-weighted); Rd_i is vertex i's fitted model (Eq. 9:
// isotropic, so only the 3D distance enters). The model is fitted to vertex frames of a unit
// laser, so the relight is the render counterpart of the truth sum out = sum_i E_i A_i s_i.
//
// The self term (xo == x_i): a vertex frame holds the exitance averaged over the vertex's area
// A_i, and the fit never saw r = 0 (the lit vertex is skipped) nor anything closer than the
// nearest neighbour, r_min. The self term is therefore the model's mean over a disc of area A_i
// centred on the vertex, R = sqrt(A_i / pi), with the distance clamped at r_min:
//   mean = Rd(r_min)                                                      when r_min >= R,
//   mean = [r_min^2 Rd(r_min) + sum_k 2 c_k (G(d_k R) - G(d_k r_min)) / d_k^2] / R^2   otherwise,
// G(x) = 1 - (1 + x) e^{-x} (dipoles: a 32-ring midpoint quadrature of the same mean). On a
// regular mesh R ~ 0.53 edges < r_min, so the self term is Rd at the nearest sampled distance, as
// the planar render clamps at 1 px (nodes/render.h). Why clamped (docs/mesh.md "Render and
// report" has the table): for exponential fits the three choices differ by a few per cent in the
// relit totals, but a dipole's near field, never sampled, makes the unclamped disc mean 4-10x
// the truth and Rd(0) diverge; on a skin1 sphere the iso_shared disc mean was 2.4x the true
// lit-vertex values, Rd(0) 5.6x, the clamp 0.94x. MeshSelfTerm::kDiscMean (unclamped) and
// kZeroDistance (Rd(0)) are kept for comparison (nodes/mesh_render_test.cc).
//
// Worked example: one vertex pair 10 mm apart, Rd = 2 e^{-0.5 r}, E_1 A_1 = 0.1, rho = 1:
// the other vertex receives 0.1 * 2 e^{-5} = 1.348e-3.
//
// Cost: O(N^2) model evaluations (pairs beyond a source's cut-off radius are skipped), output
// vertices in parallel, each sum in a fixed order, so the result does not depend on threads.

#include "model/error_metric.h"
#include "model/mesh.h"
#include "nodes/predict.h"
#include "storage/frame.h"

#include <array>
#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// How a source vertex lights itself (the header comment).
enum class MeshSelfTerm : int8_t {
  kClampedDiscMean = 0,  // the disc mean with the distance clamped at r_min (the default).
  kDiscMean = 1,         // the model's mean over the disc, r from 0 (for comparison).
  kZeroDistance = 2,     // Rd(0), the r -> 0 extrapolation (for comparison).
};

struct MeshRenderOptions {
  // Skip a pair when every channel of the source's model has fallen below this fraction of its
  // value at r = 0 (a bound from the slowest fall-off); 0 keeps every pair. Must be in [0, 1).
  double relative_cutoff = 1e-6;
  // The self term of a source vertex.
  MeshSelfTerm self_term = MeshSelfTerm::kClampedDiscMean;
  // Shadow rays start and end this far from their vertices (MeshRayCaster::Occluded), in mean
  // edge lengths.
  double shadow_epsilon_edges = 1e-3;

  // True when every field is in range; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const MeshRenderOptions& options);

// What a relight did.
struct MeshRenderStats {
  // Vertices that receive light (E_i A_i > 0) and hold a model: the sources of the sum.
  int64_t sources = 0;
  // Vertices that receive light but hold no model (failed, no samples): they light nothing.
  int64_t lit_without_model = 0;
  // Vertices without a model anywhere (their rho is still applied to what reaches them).
  int64_t vertices_without_model = 0;
  // (source, output vertex) pairs evaluated and skipped beyond the cut-off radius.
  int64_t pairs_evaluated = 0;
  int64_t pairs_skipped = 0;
  // The self terms' share of the summed output over all vertices and channels.
  double self_fraction = 0.0;
  // Total light received, sum_i E_i A_i over every vertex (with or without a model).
  double received_power = 0.0;
};

std::ostream& operator<<(std::ostream& os, const MeshRenderStats& stats);

// The self term of vertex `vertex`'s model for channel ch (the header comment), for a disc of
// area area_mm2 and the smallest sampled distance min_distance_mm; NaN when the vertex holds no
// model.
double MeshSelfResponse(const FittedField& field,
                        int vertex,
                        int channel,
                        double area_mm2,
                        double min_distance_mm,
                        MeshSelfTerm self_term);

// r_min of every vertex: the distance to its nearest neighbour (infinity for a lone vertex).
std::vector<double> NearestNeighbourDistances(const TriangleMesh& mesh);

// The relit vertex frame (N x 1, the field's channels, frame units) of the object lit by
// `light`. Throws std::invalid_argument when the field is not N x 1 for the mesh's N vertices or
// the options fail Check().
Frame RelightMesh(const TriangleMesh& mesh,
                  const FittedField& field,
                  const PointLight& light,
                  const MeshRenderOptions& options = {},
                  MeshRenderStats* stats = nullptr);

// The vertex whose model a laser at `vertex` uses: the vertex itself when it holds a model,
// otherwise the nearest (3D distance) vertex that does; -1 when none does.
int MeshModelVertex(const TriangleMesh& mesh, const FittedField& field, int vertex);

// The predicted vertex frame (N x 1) of a laser of unit power at `vertex`, with the model of
// MeshModelVertex and the distances from `vertex`; the lit vertex itself gets the self term.
// DataError when no vertex holds a model; std::invalid_argument for a vertex out of range.
Frame PredictMeshHeldOut(const TriangleMesh& mesh,
                         const FittedField& field,
                         int vertex,
                         const MeshRenderOptions& options = {});

// In mean edge lengths: vertices closer than this to the lit vertex are not scored
// (docs/mesh.md's held-out error, the mesh counterpart of kHeldOutMinSpotDistancePx).
inline constexpr double kMeshHeldOutMinDistanceEdges = 1.5;

// The held-out error of docs/mesh.md for one predicted vertex frame against its truth (both
// N x 1 with equal channels): vertices closer than kMeshHeldOutMinDistanceEdges mean edge
// lengths to the lit vertex count as near_spot; the rest as ComputeHeldOutError (model/
// error_metric.h). lit_vertex -1: no distance mask (a relit frame against its truth).
// std::invalid_argument on mismatched sizes or bad options.
HeldOutError ComputeMeshHeldOutError(const TriangleMesh& mesh,
                                     const Frame& predicted,
                                     const Frame& truth,
                                     int lit_vertex,
                                     const HeldOutOptions& options);

// Every held-out laser of a synthetic mesh sweep (truth/heldout.csv: id,vertex,x_mm,y_mm,z_mm,
// truth/heldout/NNNN.exr) predicted and scored, pooled as EvaluateHeldOut. DataError when the
// sweep has no truth/heldout.csv or a frame is missing or not N x 1.
HeldOutSummary EvaluateMeshHeldOut(const TriangleMesh& mesh,
                                   const FittedField& field,
                                   const std::string& sweep_dir,
                                   const HeldOutOptions& options);

// A perspective camera for RasteriseMesh.
struct MeshView {
  // Camera position and the point it looks at, in mm.
  Vec3 eye_mm{0, 0, 100};
  Vec3 target_mm{0, 0, 0};
  // Which way is up in the picture (need not be orthogonal to the view direction).
  Vec3 up{0, 1, 0};
  // Vertical field of view in degrees.
  double vertical_fov_deg = 30.0;
  // Picture size in pixels.
  int width = 320;
  int height = 240;

  // True when the sizes and the angle are in range and eye, target and up are not degenerate.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const MeshView& view);

// A view from +z (up +y) at the centre of the mesh's bounds, far enough that the sphere about it
// through the farthest vertex spans 80 % of the picture's shorter half-side.
MeshView DefaultMeshView(const TriangleMesh& mesh, int width = 320, int height = 240);

// What the camera sees per pixel: the front triangle (-1: background) and the perspective-
// correct barycentric weights of its three corners.
struct MeshFragments {
  int width = 0;
  int height = 0;
  std::vector<int32_t> triangle;
  std::vector<std::array<float, 3>> weight;

  // Pixels covered by a triangle.
  int64_t NumCovered() const;
};

// Z-buffered scan conversion at pixel centres (x + 0.5, y + 0.5; y down). Triangles with a
// corner behind the camera's near plane are skipped. std::invalid_argument for a view that fails
// Check() or a mesh that fails TriangleMesh::Check.
MeshFragments RasteriseFragments(const TriangleMesh& mesh, const MeshView& view);

// Gouraud shading: each covered pixel gets the weighted sum of its triangle's vertex values
// (a vertex frame N x 1, any channels); background 0. std::invalid_argument on sizes.
Frame ShadeFragments(const TriangleMesh& mesh,
                     const MeshFragments& fragments,
                     const Frame& vertex_values);

// ShadeFragments(RasteriseFragments(mesh, view)): a picture of per-vertex values.
Frame RasteriseMesh(const TriangleMesh& mesh, const Frame& vertex_values, const MeshView& view);

// 8-bit colours of a vertex frame for WritePly: v / high clamped to [0, 1], sRGB-like gamma 1/2.2,
// one channel shown as grey; high <= 0 picks the 99th percentile of the positive values.
std::vector<std::array<uint8_t, 3>> VertexColours(const Frame& vertex_values, double high = 0.0);

}  // namespace lucent
