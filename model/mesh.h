#pragma once

// Triangle meshes for complex geometry (Fuchs et al. 2005, Section 5; issue 7): the surface of a mesh scene
// and of a mesh run, with the geometry both sides need: vertex areas and normals, neighbours,
// tangent frames, ray casting and the irradiance of a point light.
//
// Conventions (docs/mesh.md): positions in mm; triangles counter-clockwise seen from outside, so
// the geometric normal (b - a) x (c - a) points out of the object. The lit points of a mesh sweep
// are vertices; distances |xo - xi| are Euclidean in 3D, as in the paper.
//
//   vertex area    A_i = (1/3) sum of the areas of the triangles around i (sums to the total);
//   point light    E_i = P max(0, n_i . l) / (4 pi |p - x_i|^2) when p is visible from x_i,
//                  l = (p - x_i) / |p - x_i|, P in the sweep laser's power units;
//   relit value    out(xo) = sum_i E_i A_i s_i(xo): the superposition of the vertex frames s_i
//                  of a laser of unit power at vertex i (truth and render use this one sum).

#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

using Vec3 = std::array<double, 3>;

// A triangle mesh: positions in mm, triangles as vertex indices, counter-clockwise from outside.
struct TriangleMesh {
  std::vector<Vec3> positions;
  std::vector<std::array<int32_t, 3>> triangles;

  int num_vertices() const { return static_cast<int>(positions.size()); }
  int num_triangles() const { return static_cast<int>(triangles.size()); }
  // True when there is at least one triangle, every position is finite and every index is in
  // range and distinct within its triangle; otherwise says why (naming the first bad element).
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const TriangleMesh& mesh);

// Vector arithmetic, inline: the Monte Carlo walk inside a mesh calls these per step
// (out of line they were 12-17 % of its time, docs/performance.md "Mesh scenes").
inline Vec3 operator+(const Vec3& a, const Vec3& b) {
  return {a[0] + b[0], a[1] + b[1], a[2] + b[2]};
}
inline Vec3 operator-(const Vec3& a, const Vec3& b) {
  return {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
}
inline Vec3 operator*(double s, const Vec3& a) { return {s * a[0], s * a[1], s * a[2]}; }
inline double Dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
inline Vec3 Cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
inline double Norm(const Vec3& a) { return std::sqrt(Dot(a, a)); }
// a / |a|; (0, 0, 1) for a zero vector.
inline Vec3 Normalized(const Vec3& a) {
  const double n = Norm(a);
  if (!(n > 0.0)) return {0, 0, 1};
  return (1.0 / n) * a;
}

// A sphere of `subdivisions` loop subdivisions of an icosahedron (10 * 4^s + 2 vertices), centred
// at the origin: the test mesh of the fit and render tests (synth builds its meshes from level
// sets).
TriangleMesh IcoSphere(double radius_mm, int subdivisions);

// A_i: one third of the area of every triangle around vertex i, in mm^2.
std::vector<double> VertexAreas(const TriangleMesh& mesh);
// Area-weighted unit normals (outward); (0, 0, 1) for a vertex in no triangle.
std::vector<Vec3> VertexNormals(const TriangleMesh& mesh);
// The vertices sharing an edge with each vertex, sorted, without duplicates.
std::vector<std::vector<int>> VertexNeighbours(const TriangleMesh& mesh);
// Mean length of the mesh's edges in mm (each edge once).
double MeanEdgeLength(const TriangleMesh& mesh);
// Axis-aligned bounds: {min, max}.
std::array<Vec3, 2> Bounds(const TriangleMesh& mesh);

// An orthonormal frame at a vertex: the normal and two tangents (tangent x bitangent = normal).
struct TangentFrame {
  Vec3 normal{0, 0, 1};
  Vec3 tangent{1, 0, 0};
  Vec3 bitangent{0, 1, 0};
};

std::ostream& operator<<(std::ostream& os, const TangentFrame& frame);

// One frame per vertex: the tangent is the global x axis projected into the tangent plane (the
// y axis where x is within 30 degrees of the normal). No continuous tangent field exists on a
// closed surface (the hairy-ball theorem), so the frame jumps where the choice switches.
std::vector<TangentFrame> VertexTangentFrames(const std::vector<Vec3>& normals);
// Direction of d projected into the frame's tangent plane: atan2(d.bitangent, d.tangent) in
// [0, 2 pi) (SPEC.md §1's theta, with x -> tangent and y -> bitangent); 0 when d is along the
// normal.
double TangentAngle(const TangentFrame& frame, const Vec3& d);

// Ray casting against a mesh through a bounding-volume hierarchy (median splits).
class MeshRayCaster {
 public:
  // The mesh must outlive the caster and pass Check().
  explicit MeshRayCaster(const TriangleMesh& mesh);
  ~MeshRayCaster();
  MeshRayCaster(MeshRayCaster&&) noexcept;
  MeshRayCaster& operator=(MeshRayCaster&&) noexcept;

  // The nearest hit of the ray origin + t dir, t in (t_min, t_max).
  struct Hit {
    double t = 0.0;
    int triangle = -1;
    // Barycentric weights of the triangle's second and third vertex.
    double u = 0.0;
    double v = 0.0;
  };
  std::optional<Hit> Intersect(const Vec3& origin,
                               const Vec3& dir,
                               double t_min,
                               double t_max) const;
  // True when the segment from `from` to `to` hits a triangle strictly between its ends (the
  // first and last `epsilon_mm` excluded, so a segment from a vertex is not blocked by the
  // triangles around it).
  bool Occluded(const Vec3& from, const Vec3& to, double epsilon_mm) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// A point light: position in mm and power in units of the sweep laser's power.
struct PointLight {
  Vec3 position_mm{0, 0, 0};
  double power = 1.0;
};

std::ostream& operator<<(std::ostream& os, const PointLight& light);

// E_i A_i of the header: the power of a point light that vertex i receives, per vertex, with the
// shadow test by `caster` (a vertex whose normal faces away receives nothing).
std::vector<double> PointLightPower(const TriangleMesh& mesh,
                                    const std::vector<Vec3>& normals,
                                    const std::vector<double>& areas,
                                    const MeshRayCaster& caster,
                                    const PointLight& light);

}  // namespace lucent
