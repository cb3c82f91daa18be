// The relight of a mesh run (nodes/mesh_render.h) on IcoSpheres of radius 10 mm with 642, 2562
// and 10242 vertices, every vertex holding the same two-term RGB model (fall-offs 2 and 0.3 per
// mm, so at the default cut-off 1e-6 a source reaches ln(1e6) / 0.3 = 46 mm: the whole sphere),
// with and without the cut-off at 1e-2 (15 mm), and the rasteriser at 320 x 240. Counters: pairs
// evaluated per second.
//
//   build/nodes/mesh_render_benchmark --benchmark_min_time=0.3
#include "model/mesh.h"
#include "nodes/mesh_render.h"

#include <benchmark/benchmark.h>

namespace lucent {
namespace {

FittedField SphereField(int n) {
  FittedField f;
  f.width = n;
  f.height = 1;
  f.channels = {"R", "G", "B"};
  f.pixel_pitch_mm = 1.0;
  f.variant = {"iso_shared", VariantKind::kExponential, 1, true, 3};
  f.points.resize(n);
  for (PointResult& r : f.points) {
    r.status = PointStatus::kFitted;
    r.model.num_channels = 3;
    r.model.shared_falloff = true;
    r.model.channel_scale = {1.0, 0.8, 0.5};
    r.model.profiles = {ExpProfile{{1.0, 0.1}, {2.0, 0.3}}};
  }
  f.texture.width = n;
  f.texture.height = 1;
  f.texture.num_channels = 3;
  f.texture.rho.assign(static_cast<size_t>(n) * 3, 1.0);
  f.texture.count.assign(f.texture.rho.size(), 1);
  return f;
}

void BM_RelightMesh(benchmark::State& state) {
  const TriangleMesh mesh = IcoSphere(10.0, static_cast<int>(state.range(0)));
  const FittedField field = SphereField(mesh.num_vertices());
  MeshRenderOptions options;
  options.relative_cutoff = state.range(1) ? 1e-2 : 1e-6;
  MeshRenderStats stats;
  for (auto _ : state) {
    Frame out = RelightMesh(mesh, field, {{30.0, 0.0, 0.0}, 1.0}, options, &stats);
    benchmark::DoNotOptimize(out.pixels.data());
  }
  state.counters["vertices"] = mesh.num_vertices();
  state.counters["pairs"] = static_cast<double>(stats.pairs_evaluated);
  state.counters["pairs_per_s"] = benchmark::Counter(static_cast<double>(stats.pairs_evaluated),
                                                     benchmark::Counter::kIsIterationInvariantRate);
}

BENCHMARK(BM_RelightMesh)
    ->Args({3, 0})
    ->Args({4, 0})
    ->Args({5, 0})
    ->Args({5, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void BM_RasteriseMesh(benchmark::State& state) {
  const TriangleMesh mesh = IcoSphere(10.0, static_cast<int>(state.range(0)));
  const MeshView view = DefaultMeshView(mesh, 320, 240);
  Frame values = Frame::Zeros(mesh.num_vertices(), 1, {"R", "G", "B"});
  for (auto _ : state) {
    Frame img = RasteriseMesh(mesh, values, view);
    benchmark::DoNotOptimize(img.pixels.data());
  }
  state.counters["vertices"] = mesh.num_vertices();
}

BENCHMARK(BM_RasteriseMesh)->Arg(3)->Arg(5)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace lucent

BENCHMARK_MAIN();
