#include "model/mesh.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <set>
#include <sstream>
#include <utility>

namespace lucent {

namespace {

constexpr double kPi = 3.14159265358979323846;

}  // namespace

bool TriangleMesh::Check(std::string* why) const {
  std::ostringstream os;
  if (triangles.empty()) {
    os << "the mesh has no triangles";
  } else {
    for (int i = 0; i < num_vertices() && os.tellp() == 0; ++i) {
      const Vec3& p = positions[i];
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
        os << "vertex " << i << ": position is not finite";
      }
    }
    for (int t = 0; t < num_triangles() && os.tellp() == 0; ++t) {
      const auto& tri = triangles[t];
      for (int k = 0; k < 3; ++k) {
        if (tri[k] < 0 || tri[k] >= num_vertices()) {
          os << "triangle " << t << ": vertex index " << tri[k] << " out of range ("
             << num_vertices() << " vertices)";
          break;
        }
      }
      if (os.tellp() == 0 && (tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2])) {
        os << "triangle " << t << ": repeats a vertex";
      }
    }
  }
  if (os.tellp() == 0) return true;
  if (why) *why = os.str();
  return false;
}

std::ostream& operator<<(std::ostream& os, const TriangleMesh& mesh) {
  return os << "TriangleMesh{" << mesh.num_vertices() << " vertices, " << mesh.num_triangles()
            << " triangles}";
}

TriangleMesh IcoSphere(double radius_mm, int subdivisions) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  TriangleMesh m;
  m.positions = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                 {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  m.triangles = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                 {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                 {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                 {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<int, int>, int> midpoint;
    auto mid = [&](int a, int b) {
      const std::pair<int, int> key{std::min(a, b), std::max(a, b)};
      auto it = midpoint.find(key);
      if (it != midpoint.end()) return it->second;
      m.positions.push_back(0.5 * (m.positions[a] + m.positions[b]));
      return midpoint[key] = m.num_vertices() - 1;
    };
    std::vector<std::array<int32_t, 3>> next;
    next.reserve(m.triangles.size() * 4);
    for (const auto& tri : m.triangles) {
      const int a = mid(tri[0], tri[1]), b = mid(tri[1], tri[2]), c = mid(tri[2], tri[0]);
      next.push_back({tri[0], a, c});
      next.push_back({tri[1], b, a});
      next.push_back({tri[2], c, b});
      next.push_back({a, b, c});
    }
    m.triangles = std::move(next);
  }
  for (Vec3& p : m.positions) p = radius_mm * Normalized(p);
  return m;
}

std::vector<double> VertexAreas(const TriangleMesh& mesh) {
  std::vector<double> area(mesh.positions.size(), 0.0);
  for (const auto& t : mesh.triangles) {
    const Vec3& a = mesh.positions[t[0]];
    const double third =
        Norm(Cross(mesh.positions[t[1]] - a, mesh.positions[t[2]] - a)) / 6.0;
    for (int k = 0; k < 3; ++k) area[t[k]] += third;
  }
  return area;
}

std::vector<Vec3> VertexNormals(const TriangleMesh& mesh) {
  std::vector<Vec3> sum(mesh.positions.size(), Vec3{0, 0, 0});
  for (const auto& t : mesh.triangles) {
    const Vec3& a = mesh.positions[t[0]];
    // |cross| is twice the area: the sum is area-weighted.
    const Vec3 n = Cross(mesh.positions[t[1]] - a, mesh.positions[t[2]] - a);
    for (int k = 0; k < 3; ++k) sum[t[k]] = sum[t[k]] + n;
  }
  for (Vec3& n : sum) n = Normalized(n);
  return sum;
}

std::vector<std::vector<int>> VertexNeighbours(const TriangleMesh& mesh) {
  std::vector<std::vector<int>> nb(mesh.positions.size());
  for (const auto& t : mesh.triangles) {
    for (int k = 0; k < 3; ++k) {
      nb[t[k]].push_back(t[(k + 1) % 3]);
      nb[t[k]].push_back(t[(k + 2) % 3]);
    }
  }
  for (auto& list : nb) {
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
  }
  return nb;
}

double MeanEdgeLength(const TriangleMesh& mesh) {
  std::set<std::pair<int, int>> edges;
  double sum = 0.0;
  for (const auto& t : mesh.triangles) {
    for (int k = 0; k < 3; ++k) {
      const int a = std::min(t[k], t[(k + 1) % 3]);
      const int b = std::max(t[k], t[(k + 1) % 3]);
      if (edges.insert({a, b}).second) sum += Norm(mesh.positions[a] - mesh.positions[b]);
    }
  }
  return edges.empty() ? 0.0 : sum / static_cast<double>(edges.size());
}

std::array<Vec3, 2> Bounds(const TriangleMesh& mesh) {
  const double inf = std::numeric_limits<double>::infinity();
  std::array<Vec3, 2> b{Vec3{inf, inf, inf}, Vec3{-inf, -inf, -inf}};
  for (const Vec3& p : mesh.positions) {
    for (int k = 0; k < 3; ++k) {
      b[0][k] = std::min(b[0][k], p[k]);
      b[1][k] = std::max(b[1][k], p[k]);
    }
  }
  return b;
}

std::ostream& operator<<(std::ostream& os, const TangentFrame& f) {
  return os << "TangentFrame{n=(" << f.normal[0] << "," << f.normal[1] << "," << f.normal[2]
            << "), t=(" << f.tangent[0] << "," << f.tangent[1] << "," << f.tangent[2] << ")}";
}

std::vector<TangentFrame> VertexTangentFrames(const std::vector<Vec3>& normals) {
  // cos 30 degrees: closer than that to the normal, x projects too short to be a stable tangent.
  const double kSwitchCos = std::sqrt(3.0) / 2.0;
  std::vector<TangentFrame> frames(normals.size());
  for (size_t i = 0; i < normals.size(); ++i) {
    TangentFrame& f = frames[i];
    f.normal = Normalized(normals[i]);
    const Vec3 axis = std::abs(f.normal[0]) < kSwitchCos ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
    f.tangent = Normalized(axis - Dot(axis, f.normal) * f.normal);
    f.bitangent = Cross(f.normal, f.tangent);
  }
  return frames;
}

double TangentAngle(const TangentFrame& frame, const Vec3& d) {
  const double x = Dot(d, frame.tangent);
  const double y = Dot(d, frame.bitangent);
  if (x == 0.0 && y == 0.0) return 0.0;
  double theta = std::atan2(y, x);
  if (theta < 0.0) theta += 2.0 * kPi;
  if (theta >= 2.0 * kPi) theta = 0.0;
  return theta;
}

// --- ray casting ---

struct MeshRayCaster::Impl {
  struct Node {
    Vec3 lo, hi;
    // Leaf: triangles [first, first + count) of `order`; inner: children left, left + 1... stored
    // as indices.
    int first = 0;
    int count = 0;
    int left = -1;
    int right = -1;
  };
  const TriangleMesh* mesh = nullptr;
  std::vector<int> order;
  std::vector<Node> nodes;

  static constexpr int kLeafSize = 4;

  int Build(int first, int count, std::vector<Vec3>* centroids) {
    Node node;
    const double inf = std::numeric_limits<double>::infinity();
    node.lo = {inf, inf, inf};
    node.hi = {-inf, -inf, -inf};
    Vec3 clo = node.lo, chi = node.hi;
    for (int i = first; i < first + count; ++i) {
      const auto& t = mesh->triangles[order[i]];
      for (int k = 0; k < 3; ++k) {
        const Vec3& p = mesh->positions[t[k]];
        for (int a = 0; a < 3; ++a) {
          node.lo[a] = std::min(node.lo[a], p[a]);
          node.hi[a] = std::max(node.hi[a], p[a]);
        }
      }
      const Vec3& c = (*centroids)[order[i]];
      for (int a = 0; a < 3; ++a) {
        clo[a] = std::min(clo[a], c[a]);
        chi[a] = std::max(chi[a], c[a]);
      }
    }
    const int index = static_cast<int>(nodes.size());
    nodes.push_back(node);
    if (count <= kLeafSize) {
      nodes[index].first = first;
      nodes[index].count = count;
      return index;
    }
    int axis = 0;
    for (int a = 1; a < 3; ++a) {
      if (chi[a] - clo[a] > chi[axis] - clo[axis]) axis = a;
    }
    const int mid = first + count / 2;
    std::nth_element(order.begin() + first, order.begin() + mid, order.begin() + first + count,
                     [&](int a, int b) { return (*centroids)[a][axis] < (*centroids)[b][axis]; });
    const int left = Build(first, mid - first, centroids);
    const int right = Build(mid, first + count - mid, centroids);
    nodes[index].left = left;
    nodes[index].right = right;
    return index;
  }

  static bool HitsBox(const Node& n, const Vec3& o, const Vec3& inv, double t0, double t1) {
    for (int a = 0; a < 3; ++a) {
      double ta = (n.lo[a] - o[a]) * inv[a];
      double tb = (n.hi[a] - o[a]) * inv[a];
      if (ta > tb) std::swap(ta, tb);
      // NaN (0 * inf) when the ray lies in a slab plane: treat as inside.
      if (ta == ta) t0 = std::max(t0, ta);
      if (tb == tb) t1 = std::min(t1, tb);
      if (t0 > t1) return false;
    }
    return true;
  }

  // Moeller-Trumbore.
  bool HitTriangle(int tri, const Vec3& o, const Vec3& d, double t_min, double t_max,
                   Hit* hit) const {
    const auto& t = mesh->triangles[tri];
    const Vec3& a = mesh->positions[t[0]];
    const Vec3 e1 = mesh->positions[t[1]] - a;
    const Vec3 e2 = mesh->positions[t[2]] - a;
    const Vec3 p = Cross(d, e2);
    const double det = Dot(e1, p);
    if (std::abs(det) < 1e-300) return false;
    const double inv = 1.0 / det;
    const Vec3 s = o - a;
    const double u = Dot(s, p) * inv;
    if (u < 0.0 || u > 1.0) return false;
    const Vec3 q = Cross(s, e1);
    const double v = Dot(d, q) * inv;
    if (v < 0.0 || u + v > 1.0) return false;
    const double tt = Dot(e2, q) * inv;
    if (!(tt > t_min && tt < t_max)) return false;
    hit->t = tt;
    hit->triangle = tri;
    hit->u = u;
    hit->v = v;
    return true;
  }
};

MeshRayCaster::MeshRayCaster(const TriangleMesh& mesh) : impl_(std::make_unique<Impl>()) {
  impl_->mesh = &mesh;
  impl_->order.resize(mesh.triangles.size());
  std::iota(impl_->order.begin(), impl_->order.end(), 0);
  std::vector<Vec3> centroids(mesh.triangles.size());
  for (size_t i = 0; i < mesh.triangles.size(); ++i) {
    const auto& t = mesh.triangles[i];
    centroids[i] = (1.0 / 3.0) * (mesh.positions[t[0]] + mesh.positions[t[1]] +
                                  mesh.positions[t[2]]);
  }
  if (!mesh.triangles.empty()) {
    impl_->nodes.reserve(2 * mesh.triangles.size() / Impl::kLeafSize + 2);
    impl_->Build(0, mesh.num_triangles(), &centroids);
  }
}

MeshRayCaster::~MeshRayCaster() = default;
MeshRayCaster::MeshRayCaster(MeshRayCaster&&) noexcept = default;
MeshRayCaster& MeshRayCaster::operator=(MeshRayCaster&&) noexcept = default;

std::optional<MeshRayCaster::Hit> MeshRayCaster::Intersect(const Vec3& origin,
                                                           const Vec3& dir,
                                                           double t_min,
                                                           double t_max) const {
  if (impl_->nodes.empty()) return std::nullopt;
  const Vec3 inv{1.0 / dir[0], 1.0 / dir[1], 1.0 / dir[2]};
  std::optional<Hit> best;
  double limit = t_max;
  int stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Impl::Node& n = impl_->nodes[stack[--top]];
    if (!Impl::HitsBox(n, origin, inv, t_min, limit)) continue;
    if (n.left < 0) {
      for (int i = n.first; i < n.first + n.count; ++i) {
        Hit h;
        if (impl_->HitTriangle(impl_->order[i], origin, dir, t_min, limit, &h)) {
          best = h;
          limit = h.t;
        }
      }
    } else if (top + 2 <= 128) {
      stack[top++] = n.left;
      stack[top++] = n.right;
    }
  }
  return best;
}

bool MeshRayCaster::Occluded(const Vec3& from, const Vec3& to, double epsilon_mm) const {
  const Vec3 d = to - from;
  const double length = Norm(d);
  if (!(length > 2.0 * epsilon_mm)) return false;
  const Vec3 dir = (1.0 / length) * d;
  return Intersect(from, dir, epsilon_mm, length - epsilon_mm).has_value();
}

std::ostream& operator<<(std::ostream& os, const PointLight& light) {
  return os << "PointLight{(" << light.position_mm[0] << "," << light.position_mm[1] << ","
            << light.position_mm[2] << ") mm, power " << light.power << "}";
}

std::vector<double> PointLightPower(const TriangleMesh& mesh,
                                    const std::vector<Vec3>& normals,
                                    const std::vector<double>& areas,
                                    const MeshRayCaster& caster,
                                    const PointLight& light) {
  // The shadow ray starts this far off the surface (a fraction of the mesh's scale) so that the
  // triangles around the vertex do not shadow it.
  const double epsilon = 1e-3 * std::max(MeanEdgeLength(mesh), 1e-9);
  std::vector<double> power(mesh.positions.size(), 0.0);
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    const Vec3 to_light = light.position_mm - mesh.positions[i];
    const double d2 = Dot(to_light, to_light);
    if (!(d2 > 0.0)) continue;
    const double cos_i = Dot(normals[i], to_light) / std::sqrt(d2);
    if (cos_i <= 0.0) continue;
    const Vec3 start = mesh.positions[i] + epsilon * normals[i];
    if (caster.Occluded(start, light.position_mm, epsilon)) continue;
    power[i] = light.power * cos_i / (4.0 * kPi * d2) * areas[i];
  }
  return power;
}

}  // namespace lucent
