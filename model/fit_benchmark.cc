// Fits per second of the exponential fitter (model/exp_fitter.h) on 500-sample profiles with 2%
// lognormal noise: isotropic n = 1, 2, 3 and anisotropic L = 8 (n = 3), one and two threads, on
// two layouts of the distances:
//   grid:   the 488 pixel centres (pitch 0.12 mm) within 1.5 mm of the lit pixel; every
//           distance occurs up to 8 times, which the fitter merges into one weighted row (66);
//   random: 500 distinct distances, uniform over the disc of radius 1.5 mm.
// And isotropic n = 3 (and L = 8) on one thread with each solver back-end, so that the default
// back-end is chosen by measurement. Every case fits a pool of pre-generated profiles (true
// parameters jittered per profile) once per benchmark iteration; threads split the pool.
//
//   <build>/model/fit_benchmark                        # the whole table, ~25 s on 2 cores
//   <build>/model/fit_benchmark --benchmark_filter=solver/
//
// Counters: fits_per_s (= items_per_second), s_per_fit, and per fit the mean solver iterations
// (summed over every solve of the fit), the fraction converged and the mean final cost.

#include "model/exp_fitter.h"
#include "model/fit_fixtures.h"

#include <benchmark/benchmark.h>

#include <cmath>
#include <functional>
#include <map>
#include <random>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

namespace lucent {
namespace {

// Camera pixel pitch on the sample, and the radius of the samples around the lit point.
constexpr double kPitchMm = 0.12;
constexpr double kRadiusMm = 1.5;
// Samples of the random layout (the grid has 488).
constexpr int kRandomSamples = 500;
// Standard deviation of the lognormal noise.
constexpr double kNoise = 0.02;

// How the sample distances are laid out around the lit point.
enum class Layout { kGrid, kRandom };

// One benchmark case.
struct Case {
  int terms = 3;
  int segments = 1;
  Layout layout = Layout::kGrid;
  FitSolver solver = FitSolver::kTinySolver;
  int threads = 1;
  // Profiles in the pool: fewer for the slower anisotropic fits keeps an iteration short.
  int pool_size = 256;
};

// Positions of the samples (values left zero).
PointSamples Positions(Layout layout, std::mt19937* rng) {
  PointSamples s;
  if (layout == Layout::kGrid) {
    s = fixtures::GridSamples(kPitchMm, kRadiusMm, /*channels=*/1);
  } else {
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    // Uniform over the disc outside the lit pixel, as a camera's samples are.
    const double r_min = 0.5 * kPitchMm;
    for (int i = 0; i < kRandomSamples; ++i) {
      const double u = unit(*rng);
      s.r_mm.push_back(std::sqrt(r_min * r_min + u * (kRadiusMm * kRadiusMm - r_min * r_min)));
      s.theta.push_back(kTwoPi * unit(*rng));
    }
  }
  s.value.assign(s.r_mm.size(), 0.0);
  return s;
}

// The profile family of each n, jittered by ~10% per parameter so that the pool is not one
// problem repeated (fall-offs stay ordered: neighbours are 4x apart).
ExpProfile JitteredProfile(int terms, std::mt19937* rng) {
  static const ExpProfile kBase[3] = {
      {{1.0}, {2.0}}, {{3.0, 0.5}, {8.0, 1.5}}, {{10.0, 2.0, 0.3}, {20.0, 5.0, 1.2}}};
  std::normal_distribution<double> gauss(0.0, 0.1);
  ExpProfile p = kBase[terms - 1];
  for (int k = 0; k < terms; ++k) {
    p.c[k] *= std::exp(gauss(*rng));
    p.falloff_per_mm[k] *= std::exp(gauss(*rng));
  }
  return p;
}

// One noisy profile of the case: isotropic, or L segments whose fall-offs stretch by up to 15%
// towards a random direction.
PointSamples MakeProfile(const Case& c, std::mt19937* rng) {
  PointSamples s = Positions(c.layout, rng);
  const ExpProfile base = JitteredProfile(c.terms, rng);
  PointModel truth;
  truth.num_segments = c.segments;
  std::uniform_real_distribution<double> angle(0.0, kTwoPi);
  const double tilt = angle(*rng);
  for (int l = 0; l < c.segments; ++l) {
    ExpProfile segment = base;
    const double stretch =
        c.segments == 1 ? 1.0 : 1.0 + 0.15 * std::cos(kTwoPi * l / c.segments - tilt);
    for (double& d : segment.falloff_per_mm) d /= stretch;
    truth.profiles.push_back(segment);
  }
  fixtures::Synthesize(truth, kNoise, rng, &s);
  return s;
}

// The pool of a case's data (not of its solver or threads), generated once per run.
const std::vector<PointSamples>& Pool(const Case& c) {
  static std::map<std::tuple<int, int, int, int>, std::vector<PointSamples>> pools;
  const auto key = std::make_tuple(c.terms, c.segments, static_cast<int>(c.layout), c.pool_size);
  auto it = pools.find(key);
  if (it != pools.end()) return it->second;
  std::mt19937 rng(1234u + 17u * c.terms + 131u * c.segments + static_cast<int>(c.layout));
  std::vector<PointSamples> pool;
  for (int j = 0; j < c.pool_size; ++j) pool.push_back(MakeProfile(c, &rng));
  return pools.emplace(key, std::move(pool)).first->second;
}

// What the fits of one worker add up to.
struct Tally {
  long iterations = 0;
  long converged = 0;
  double final_cost = 0.0;
};

// Fits every `stride`-th profile of the pool from `first` on.
void FitShare(const std::vector<PointSamples>& pool,
              const ExpFitOptions& options,
              int first,
              int stride,
              Tally* tally) {
  for (size_t j = first; j < pool.size(); j += stride) {
    const PointFit fit = FitPointModel(pool[j], options);
    tally->iterations += fit.report.iterations;
    tally->converged += fit.report.converged ? 1 : 0;
    tally->final_cost += fit.report.final_cost;
    benchmark::DoNotOptimize(fit.model.profiles.data());
  }
}

// Fits the whole pool of a case once per iteration, on c.threads threads.
void BM_Fit(benchmark::State& state, Case c) {
  const std::vector<PointSamples>& pool = Pool(c);
  ExpFitOptions options;
  options.max_terms = c.terms;
  options.num_segments = c.segments;
  options.solver = c.solver;
  std::vector<Tally> tallies(c.threads);
  long fits = 0;
  for (auto _ : state) {
    if (c.threads == 1) {
      FitShare(pool, options, 0, 1, &tallies[0]);
    } else {
      // Threads are started per iteration: ~50 us against an iteration of tens of ms.
      std::vector<std::thread> workers;
      for (int t = 0; t < c.threads; ++t)
        workers.emplace_back(
            FitShare, std::cref(pool), std::cref(options), t, c.threads, &tallies[t]);
      for (std::thread& w : workers) w.join();
    }
    fits += static_cast<long>(pool.size());
  }
  Tally total;
  for (const Tally& t : tallies) {
    total.iterations += t.iterations;
    total.converged += t.converged;
    total.final_cost += t.final_cost;
  }
  state.SetItemsProcessed(fits);
  state.counters["fits_per_s"] = benchmark::Counter(fits, benchmark::Counter::kIsRate);
  state.counters["s_per_fit"] =
      benchmark::Counter(fits, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["iterations"] = fits > 0 ? double(total.iterations) / fits : 0.0;
  state.counters["converged"] = fits > 0 ? double(total.converged) / fits : 0.0;
  // The back-ends must agree on it: a faster back-end that stops at a worse optimum is no gain.
  state.counters["final_cost"] = fits > 0 ? total.final_cost / fits : 0.0;
  state.counters["samples"] = pool.empty() ? 0.0 : pool[0].size();
}

// Registers one case as group/model/layout/solver/threads:T.
void Register(const std::string& group, const Case& c) {
  std::string name =
      group + "/" + (c.segments == 1 ? "iso" : "aniso_L" + std::to_string(c.segments)) + "_n" +
      std::to_string(c.terms) + "/" + (c.layout == Layout::kGrid ? "grid" : "random") + "/" +
      std::string(ToString(c.solver)) + "/threads:" + std::to_string(c.threads);
  benchmark::RegisterBenchmark(name.c_str(), BM_Fit, c)
      ->UseRealTime()  // the workers' CPU time is not the main thread's
      ->Unit(benchmark::kMillisecond)
      ->MinTime(0.5);
}

// The table of the module comment: every model, layout and thread count with TinySolver, then
// the back-ends against each other.
void RegisterAll() {
  for (Layout layout : {Layout::kGrid, Layout::kRandom}) {
    for (int threads : {1, 2}) {
      for (int terms : {1, 2, 3}) {
        Case c;
        c.terms = terms;
        c.layout = layout;
        c.threads = threads;
        Register("fit", c);
      }
      Case aniso;
      aniso.segments = 8;
      aniso.layout = layout;
      aniso.threads = threads;
      aniso.pool_size = 64;
      Register("fit", aniso);
    }
  }
  for (Layout layout : {Layout::kGrid, Layout::kRandom})
    for (FitSolver solver :
         {FitSolver::kTinySolver, FitSolver::kCeresProblem, FitSolver::kVariableProjection}) {
      Case c;
      c.layout = layout;
      c.solver = solver;
      Register("solver", c);
      if (layout == Layout::kGrid) {
        Case aniso = c;
        aniso.segments = 8;
        aniso.pool_size = 64;
        Register("solver", aniso);
      }
    }
}

}  // namespace
}  // namespace lucent

int main(int argc, char** argv) {
  lucent::RegisterAll();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
