// The diffuse render of fields of 16 to 128 px (nodes/render.h). Every point holds the same
// two-term isotropic RGB model with fall-offs like the default scene's (light decays over ~1 mm;
// 5 and 1.5 per mm at its 0.25 mm pitch: 1.25 and 0.375 per pixel, a cut-off radius of ~19 px
// at 1e-4), so the cut-off radius is fixed and the cost should grow with field area x cut-off
// area, not with field area squared. Counters: pairs evaluated per
// second and the cut-off radius in pixels.
//
//   build-render/nodes/render_benchmark --benchmark_min_time=0.5
#include "model/exp_profile.h"
#include "nodes/render.h"

#include <benchmark/benchmark.h>

#include <string>
#include <vector>

namespace lucent {
namespace {

FittedField BenchField(int size) {
  FittedField f;
  f.width = size;
  f.height = size;
  f.channels = {"R", "G", "B"};
  f.pixel_pitch_mm = 0.25;
  f.variant = VariantSpec{"iso_channel", VariantKind::kExponential, 1, false, 3};
  f.points.resize(static_cast<size_t>(size) * size);
  for (PointResult& r : f.points) {
    r.status = PointStatus::kFitted;
    std::vector<ExpProfile> per_channel;
    for (int ch = 0; ch < 3; ++ch)
      per_channel.push_back(ExpProfile{{1.0, 0.05}, {5.0 + ch, 1.5 + 0.2 * ch}});
    r.model = MakeIsotropicModel(per_channel);
  }
  f.texture.width = size;
  f.texture.height = size;
  f.texture.num_channels = 3;
  f.texture.rho.assign(f.points.size() * 3, 1.0);
  f.texture.count.assign(f.texture.rho.size(), 1);
  return f;
}

void BM_RenderDiffuse(benchmark::State& state) {
  const FittedField field = BenchField(static_cast<int>(state.range(0)));
  RenderOptions options;
  options.relative_cutoff = state.range(1) ? 1e-4 : 0.0;
  RenderStats stats;
  for (auto _ : state) {
    Frame out = RenderDiffuse(field, options, &stats);
    benchmark::DoNotOptimize(out.pixels.data());
  }
  state.counters["pairs"] = static_cast<double>(stats.pairs_evaluated);
  state.counters["pairs_per_s"] = benchmark::Counter(static_cast<double>(stats.pairs_evaluated),
                                                     benchmark::Counter::kIsIterationInvariantRate);
  state.counters["radius_px"] = stats.cutoff_radius_mm_max / field.pixel_pitch_mm;
}

// {field size, cut-off on}; without the cut-off only up to 64 px (128 px would take minutes).
BENCHMARK(BM_RenderDiffuse)
    ->Args({16, 1})
    ->Args({32, 1})
    ->Args({64, 1})
    ->Args({128, 1})
    ->Args({16, 0})
    ->Args({32, 0})
    ->Args({64, 0})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace lucent

BENCHMARK_MAIN();
