#include "nodes/test_mesh_sweep.h"

#include <cmath>
#include <filesystem>
#include <random>

#include "storage/exr_io.h"
#include "storage/mesh_sweep.h"
#include "storage/ply.h"
#include "storage/sweep_manifest.h"

namespace lucent {

double TestMeshTexture(const TestMeshSweepOptions& o, const Vec3& p) {
  return 1.0 + o.texture_amplitude * std::sin(p[0] / 1.5);
}

double TestMeshValue(const TestMeshSweepOptions& o,
                     const TriangleMesh& mesh,
                     const std::vector<TangentFrame>& frames,
                     int lit,
                     int xo,
                     int ch) {
  const Vec3 d = mesh.positions[xo] - mesh.positions[lit];
  const double along = Dot(d, frames[lit].tangent);
  const Vec3 across = d - along * frames[lit].tangent;
  const double r = std::sqrt(Dot(across, across) + along * along / (o.stretch * o.stretch));
  double v = TestMeshTexture(o, mesh.positions[xo]) * o.channel_scale[ch] * o.profile.Eval(r);
  if (xo == lit) v *= o.lit_vertex_gain;
  return v;
}

TriangleMesh WriteTestMeshSweep(const std::string& dir, const TestMeshSweepOptions& o) {
  namespace fs = std::filesystem;
  fs::remove_all(dir);
  fs::create_directories(fs::path(dir) / "frames");
  fs::create_directories(fs::path(dir) / "truth" / "heldout");
  const TriangleMesh mesh = IcoSphere(o.radius_mm, o.subdivisions);
  const std::vector<TangentFrame> frames = VertexTangentFrames(VertexNormals(mesh));
  WritePly((fs::path(dir) / "mesh.ply").string(), mesh);
  const int n = mesh.num_vertices();
  const int channels = static_cast<int>(o.channels.size());
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<MeshLightRow> lights, heldout;
  for (int v = 0; v < n; ++v) {
    const bool held = o.heldout_stride > 0 && v % o.heldout_stride == o.heldout_stride / 2;
    Frame f = Frame::Zeros(n, 1, o.channels);
    for (int xo = 0; xo < n; ++xo)
      for (int ch = 0; ch < channels; ++ch) {
        double value = TestMeshValue(o, mesh, frames, v, xo, ch);
        if (!held) value += o.read_noise * noise(rng);
        f.at(xo, 0, ch) = static_cast<float>(value);
      }
    char name[32];
    if (held) {
      const int id = static_cast<int>(heldout.size());
      std::snprintf(name, sizeof(name), "%04d.exr", id);
      WriteExrFrame((fs::path(dir) / "truth" / "heldout" / name).string(), f);
      heldout.push_back({id, v, mesh.positions[v]});
    } else {
      std::snprintf(name, sizeof(name), "%06d.exr", static_cast<int>(lights.size()));
      WriteExrFrame((fs::path(dir) / "frames" / name).string(), f);
      lights.push_back({static_cast<int>(lights.size()), v, mesh.positions[v]});
    }
  }
  WriteMeshLightsCsv((fs::path(dir) / "lights.csv").string(), "frame", lights);
  if (!heldout.empty())
    WriteMeshLightsCsv((fs::path(dir) / "truth" / "heldout.csv").string(), "id", heldout);
  SweepManifest m;
  m.kind = SweepKind::kMesh;
  m.mesh = "mesh.ply";
  m.lights = "lights.csv";
  m.channels = o.channels;
  m.frames_glob = "frames/*.exr";
  m.noise_floor = std::max(o.read_noise, 1e-12);
  WriteSweepManifest(dir, m);
  return mesh;
}

}  // namespace lucent
