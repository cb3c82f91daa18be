// The Monte Carlo noise and cost of a mesh scene's vertex frames (synth/mesh_transport.h):
// three vertices (10, 100, 200) rendered twice with different seeds at `paths` paths on the
// calling thread; noise = RMS of ln(a / b) / sqrt(2) (one render's) over the values above
// 3 x 1e-5 (mesh_test's 3 noise floors) at least 1.5 mean edges from the lit vertex, as the
// held-out error counts them (docs/mesh.md).
//
//   LUCENT_SCENE=configs/scenes/mesh_test.yaml <build>/synth/mesh_transport_benchmark
//
// Without LUCENT_SCENE: LUCENT_SOURCE_DIR/configs/scenes/mesh_test.yaml (or ./configs/...).

#include "synth/mesh_scene.h"

#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>

namespace lucent {
namespace {

std::string ScenePath() {
  if (const char* scene = std::getenv("LUCENT_SCENE")) return scene;
  const char* root = std::getenv("LUCENT_SOURCE_DIR");
  return (std::filesystem::path(root ? root : ".") / "configs/scenes/mesh_test.yaml").string();
}

void BM_MeshNoise(benchmark::State& state) {
  const MeshSceneOptions scene = ParseMeshScene(YamlMap::LoadFile(ScenePath()));
  const std::unique_ptr<const MeshObject> object = MeshObject::Build(scene);
  const TriangleMesh& mesh = object->mesh;
  const double edge = MeanEdgeLength(mesh);
  MeshTransportOptions o = scene.transport;
  o.paths = static_cast<uint64_t>(state.range(0));
  o.threads = 1;
  double sum2 = 0.0, cpu = 0.0;
  uint64_t values = 0, events = 0;
  for (auto _ : state) {
    for (int vertex : {10, 100, 200}) {
      if (vertex >= mesh.num_vertices()) continue;
      MeshTransportStats sa, sb;
      const Frame a = object->transport->RenderVertex(vertex, 1.0, o, 1, &sa);
      const Frame b = object->transport->RenderVertex(vertex, 1.0, o, 2, &sb);
      events += sa.scattering_events + sb.scattering_events;
      cpu += sa.cpu_seconds + sb.cpu_seconds;
      for (int i = 0; i < a.width; ++i) {
        if (Norm(mesh.positions[i] - mesh.positions[vertex]) < 1.5 * edge) continue;
        for (int c = 0; c < a.num_channels(); ++c) {
          const double va = a.at(i, 0, c), vb = b.at(i, 0, c);
          if (va > 3e-5 && vb > 3e-5) {
            sum2 += std::log(va / vb) * std::log(va / vb);
            ++values;
          }
        }
      }
    }
  }
  state.counters["vertices"] = mesh.num_vertices();
  state.counters["noise"] = values > 0 ? std::sqrt(sum2 / values / 2.0) : 0.0;
  state.counters["values"] = static_cast<double>(values);
  state.counters["events_per_cpu_s"] = cpu > 0.0 ? events / cpu : 0.0;
}
BENCHMARK(BM_MeshNoise)->Arg(2000)->Arg(8000)->Arg(32000)->Iterations(1)->Unit(benchmark::kSecond);

}  // namespace
}  // namespace lucent

BENCHMARK_MAIN();
