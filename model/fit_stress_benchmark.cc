// Numerical stability at scale (issue 6): a million random profiles of the stress suite's
// distributions (model/stress_profiles.h: 1..3 terms, scales 1e-8..1e8, fall-offs 0.05..50 /mm,
// 3..5,000 samples, 0-20 % noise, outliers, nearly equal fall-offs) through FitProfile with each
// solver back-end. Counts converged, reduced order and failed by reason; any NaN parameter,
// non-finite cost, invalid profile or exception is a bug and is printed with the one call that
// reproduces it (MakeStressProfile(seed, index) is a pure function). Worst-case and percentile
// errors (logE against the generating profile, model/stress_profiles.h) over the converged fits,
// and over the well-posed ones as model/exp_fitter_stress_test.cc defines them.
//
//   build/model/fit_stress_benchmark [--profiles N] [--first I] [--seed S] [--threads T]
//                                    [--solver tiny_solver|ceres_problem|variable_projection|all]
//                                    [--budget all|radial_bins|subsample] [--radial-bins B]
//                                    [--max-seconds S] [--trace 1]
//   build/model/fit_stress_benchmark --show I [--seed S] [--budget ...]  # one profile, printed
//
// --budget is ExpFitOptions::sample_budget: `all` (the fitter's default, every sample a row) or
// the pipeline's `radial_bins` (64 bins of sqrt(r); the fit of a 5,000-sample profile then
// solves on 64 rows). Per profile the thread CPU time is kept: the report gives the time by
// sample count and the slowest profiles, so that where the time goes can be read off.
//
// It takes minutes (a benchmark, never a test); the figures are in docs/performance.md.

#include "model/exp_fitter.h"
#include "model/stress_profiles.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <malloc.h>
#include <map>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <time.h>
#include <vector>

namespace lucent {
namespace {

// Sample-count classes of the time table: [3, 30), [30, 300), [300, 3000), [3000, 5000].
constexpr int kSizeClassEdges[] = {30, 300, 3000};
const char* const kSizeClassNames[] = {"3-29", "30-299", "300-2999", "3000-5000"};
constexpr size_t kSlowest = 8;

int SizeClass(int samples) {
  int c = 0;
  while (c < 3 && samples >= kSizeClassEdges[c]) ++c;
  return c;
}

double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

// What one solver did over the profiles.
struct Tally {
  int64_t profiles = 0;
  int64_t converged = 0;
  int64_t reduced_order = 0;
  int64_t well_posed = 0;
  int64_t well_posed_converged = 0;
  std::map<FitFailure, int64_t> failures;
  // Bugs: NaN/invalid results and exceptions, each with its index.
  std::vector<std::pair<uint64_t, std::string>> bugs;
  // logE against the truth of converged fits (all, and well-posed only).
  std::vector<float> errors;
  std::vector<float> well_posed_errors;
  double worst_error = 0.0;
  uint64_t worst_index = 0;
  double worst_well_posed_error = 0.0;
  uint64_t worst_well_posed_index = 0;
  double seconds = 0.0;
  // Thread CPU seconds and profiles per sample-count class (kSizeClasses), and the slowest
  // profiles (index, samples, CPU s), kept sorted, at most kSlowest.
  double class_cpu[4] = {0, 0, 0, 0};
  int64_t class_count[4] = {0, 0, 0, 0};
  struct Slow {
    uint64_t index;
    int samples;
    double cpu_s;
    int iterations;
    int terms;
  };
  std::vector<Slow> slowest;

  void AddSlow(const Slow& s) {
    if (slowest.size() >= kSlowest && s.cpu_s <= slowest.back().cpu_s) return;
    slowest.push_back(s);
    std::sort(slowest.begin(), slowest.end(), [](const Slow& a, const Slow& b) {
      return a.cpu_s > b.cpu_s;
    });
    if (slowest.size() > kSlowest) slowest.pop_back();
  }

  void Add(const Tally& o) {
    for (int c = 0; c < 4; ++c) {
      class_cpu[c] += o.class_cpu[c];
      class_count[c] += o.class_count[c];
    }
    for (const Slow& x : o.slowest) AddSlow(x);
    profiles += o.profiles;
    converged += o.converged;
    reduced_order += o.reduced_order;
    well_posed += o.well_posed;
    well_posed_converged += o.well_posed_converged;
    for (const auto& [f, n] : o.failures) failures[f] += n;
    bugs.insert(bugs.end(), o.bugs.begin(), o.bugs.end());
    errors.insert(errors.end(), o.errors.begin(), o.errors.end());
    well_posed_errors.insert(
        well_posed_errors.end(), o.well_posed_errors.begin(), o.well_posed_errors.end());
    if (o.worst_error > worst_error) {
      worst_error = o.worst_error;
      worst_index = o.worst_index;
    }
    if (o.worst_well_posed_error > worst_well_posed_error) {
      worst_well_posed_error = o.worst_well_posed_error;
      worst_well_posed_index = o.worst_well_posed_index;
    }
  }
};

void FitOne(uint64_t seed, uint64_t i, const ExpFitOptions& options, Tally* t) {
  ++t->profiles;
  try {
    const StressProfile p = MakeStressProfile(seed, i);
    const double cpu0 = ThreadCpuSeconds();
    const ProfileFit fit =
        FitProfile(p.r_mm.data(), p.value.data(), static_cast<int>(p.r_mm.size()), options);
    const double cpu = ThreadCpuSeconds() - cpu0;
    const int samples = static_cast<int>(p.r_mm.size());
    t->class_cpu[SizeClass(samples)] += cpu;
    ++t->class_count[SizeClass(samples)];
    t->AddSlow({i, samples, cpu, fit.report.iterations, fit.profile.num_terms()});
    const bool well_posed = IsWellPosed(p);
    t->well_posed += well_posed;
    if (fit.report.converged) {
      if (!fit.profile.IsValid() || !std::isfinite(fit.report.final_cost)) {
        std::ostringstream what;
        what << "converged with "
             << (fit.profile.IsValid() ? "a non-finite cost" : "an invalid profile") << ": "
             << fit.profile << " " << fit.report;
        t->bugs.push_back({i, what.str()});
        return;
      }
      ++t->converged;
      if (fit.profile.num_terms() < options.max_terms) ++t->reduced_order;
      const double e = LogErrorAgainstTruth(fit.profile, p);
      if (!std::isfinite(e)) {
        t->bugs.push_back({i, "non-finite error against the truth"});
        return;
      }
      t->errors.push_back(static_cast<float>(e));
      if (e > t->worst_error) {
        t->worst_error = e;
        t->worst_index = i;
      }
      if (well_posed) {
        ++t->well_posed_converged;
        t->well_posed_errors.push_back(static_cast<float>(e));
        if (e > t->worst_well_posed_error) {
          t->worst_well_posed_error = e;
          t->worst_well_posed_index = i;
        }
      }
    } else {
      ++t->failures[fit.report.failure];
      if (fit.profile.num_terms() != 0) t->bugs.push_back({i, "failed fit that still holds terms"});
      if (fit.report.failure == FitFailure::kNone)
        t->bugs.push_back({i, "failed fit without a reason"});
    }
  } catch (const std::exception& e) {
    t->bugs.push_back({i, std::string("exception: ") + e.what()});
  }
}

double Percentile(std::vector<float> v, double q) {
  if (v.empty()) return std::nan("");
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1)));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

// Fits profiles [first, first + profiles) on `threads` threads, stopping (at a chunk boundary)
// once max_seconds have passed; with `trace` each index goes to stderr before its fit, so that a
// message a back-end prints (Ceres' glog) can be tied to its profile.
Tally RunSolver(const ExpFitOptions& base,
                FitSolver solver,
                uint64_t seed,
                int64_t first,
                int64_t profiles,
                int threads,
                double max_seconds,
                bool trace) {
  ExpFitOptions options = base;
  options.solver = solver;
  std::vector<Tally> parts(threads);
  std::atomic<int64_t> next{first};
  const int64_t last = first + profiles;
  const auto start = std::chrono::steady_clock::now();
  std::vector<std::thread> workers;
  for (int w = 0; w < threads; ++w)
    workers.emplace_back([&, w] {
      for (;;) {
        const int64_t begin = next.fetch_add(100);
        if (begin >= last) return;
        const double elapsed =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        if (elapsed > max_seconds) return;
        // A sign of life on long runs (stderr, every 100,000 profiles).
        if ((begin - first) % 100000 == 0 && begin > first)
          std::fprintf(stderr,
                       "%s: %lld profiles started after %.0f s\n",
                       std::string(ToString(solver)).c_str(),
                       static_cast<long long>(begin - first),
                       elapsed);
        const int64_t end = std::min<int64_t>(last, begin + 100);
        for (int64_t i = begin; i < end; ++i) {
          if (trace) std::fprintf(stderr, "profile %lld\n", static_cast<long long>(i));
          FitOne(seed, static_cast<uint64_t>(i), options, &parts[w]);
        }
      }
    });
  for (std::thread& w : workers) w.join();
  Tally total;
  for (const Tally& p : parts) total.Add(p);
  total.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return total;
}

void Print(FitSolver solver, uint64_t seed, const Tally& t) {
  std::printf("\n%s: %lld profiles in %.1f s (%.0f fits/s)\n",
              std::string(ToString(solver)).c_str(),
              static_cast<long long>(t.profiles),
              t.seconds,
              t.profiles / std::max(1e-9, t.seconds));
  std::printf("  converged      %10lld (%.3f %%), of which reduced order %lld\n",
              static_cast<long long>(t.converged),
              100.0 * t.converged / std::max<int64_t>(1, t.profiles),
              static_cast<long long>(t.reduced_order));
  for (const auto& [failure, n] : t.failures)
    std::printf("  failed: %-22s %10lld\n",
                std::string(ToString(failure)).c_str(),
                static_cast<long long>(n));
  std::printf("  well-posed     %10lld, converged %lld (%.3f %%)\n",
              static_cast<long long>(t.well_posed),
              static_cast<long long>(t.well_posed_converged),
              100.0 * t.well_posed_converged / std::max<int64_t>(1, t.well_posed));
  std::printf(
      "  logE vs truth, converged:  median %.4f  p99 %.4f  p99.9 %.4f  worst %.4f "
      "(MakeStressProfile(%llu, %llu))\n",
      Percentile(t.errors, 0.5),
      Percentile(t.errors, 0.99),
      Percentile(t.errors, 0.999),
      t.worst_error,
      static_cast<unsigned long long>(seed),
      static_cast<unsigned long long>(t.worst_index));
  std::printf(
      "  logE vs truth, well-posed: median %.4f  p99 %.4f  p99.9 %.4f  worst %.4f "
      "(MakeStressProfile(%llu, %llu))\n",
      Percentile(t.well_posed_errors, 0.5),
      Percentile(t.well_posed_errors, 0.99),
      Percentile(t.well_posed_errors, 0.999),
      t.worst_well_posed_error,
      static_cast<unsigned long long>(seed),
      static_cast<unsigned long long>(t.worst_well_posed_index));
  double cpu = 0.0;
  for (double c : t.class_cpu) cpu += c;
  std::printf("  fit CPU time by samples per profile (%.1f CPU s in all):\n", cpu);
  for (int c = 0; c < 4; ++c)
    std::printf("    %-10s %9lld profiles  %7.1f CPU s (%4.1f %%)  %8.3f ms per fit\n",
                kSizeClassNames[c],
                static_cast<long long>(t.class_count[c]),
                t.class_cpu[c],
                100.0 * t.class_cpu[c] / std::max(1e-9, cpu),
                1e3 * t.class_cpu[c] / std::max<int64_t>(1, t.class_count[c]));
  std::printf("  slowest fits:\n");
  for (const Tally::Slow& x : t.slowest)
    std::printf("    MakeStressProfile(%llu, %llu): %d samples, %.1f ms CPU, %d iterations, %d terms\n",
                static_cast<unsigned long long>(seed),
                static_cast<unsigned long long>(x.index),
                x.samples,
                1e3 * x.cpu_s,
                x.iterations,
                x.terms);
  std::printf("  BUGS (NaN, invalid result, exception): %zu\n", t.bugs.size());
  for (size_t k = 0; k < t.bugs.size() && k < 20; ++k)
    std::printf("    MakeStressProfile(%llu, %llu): %s\n",
                static_cast<unsigned long long>(seed),
                static_cast<unsigned long long>(t.bugs[k].first),
                t.bugs[k].second.c_str());
  std::fflush(stdout);
}

}  // namespace
}  // namespace lucent

int main(int argc, char** argv) {
  using namespace lucent;
  // As apps/main.cc: solver buffers stay in the heap instead of being mmap'd per fit.
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  ExpFitOptions base;
  base.max_terms = 3;
  std::string budget = "all";
  int64_t profiles = 1000000;
  int64_t first = 0;
  uint64_t seed = 2026;
  double max_seconds = 1e30;
  int64_t show = -1;
  bool trace = false;
  std::string solver = "tiny_solver";
  int threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  for (int a = 1; a + 1 < argc; a += 2) {
    const std::string key = argv[a], value = argv[a + 1];
    if (key == "--profiles")
      profiles = std::atoll(value.c_str());
    else if (key == "--first")
      first = std::atoll(value.c_str());
    else if (key == "--max-seconds")
      max_seconds = std::atof(value.c_str());
    else if (key == "--show")
      show = std::atoll(value.c_str());
    else if (key == "--trace")
      trace = value == "1";
    else if (key == "--seed")
      seed = std::strtoull(value.c_str(), nullptr, 10);
    else if (key == "--solver")
      solver = value;
    else if (key == "--budget")
      budget = value;
    else if (key == "--radial-bins")
      base.radial_bins = std::atoi(value.c_str());
    else if (key == "--threads")
      threads = std::max(1, std::atoi(value.c_str()));
    else {
      std::fprintf(stderr, "fit_stress_benchmark: unknown option %s\n", key.c_str());
      return 2;
    }
  }
  if (budget == "all")
    base.sample_budget = SampleBudget::kAll;
  else if (budget == "radial_bins")
    base.sample_budget = SampleBudget::kRadialBins;
  else if (budget == "subsample")
    base.sample_budget = SampleBudget::kSubsample;
  else {
    std::fprintf(stderr, "fit_stress_benchmark: unknown budget %s\n", budget.c_str());
    return 2;
  }
  std::string why;
  if (!base.Check(&why)) {
    std::fprintf(stderr, "fit_stress_benchmark: %s\n", why.c_str());
    return 2;
  }
  if (show >= 0) {
    const StressProfile p = MakeStressProfile(seed, static_cast<uint64_t>(show));
    ExpFitOptions options = base;
    for (const auto& [name, s] :
         {std::pair{"tiny_solver", FitSolver::kTinySolver},
          std::pair{"ceres_problem", FitSolver::kCeresProblem},
          std::pair{"variable_projection", FitSolver::kVariableProjection}}) {
      options.solver = s;
      const ProfileFit fit =
          FitProfile(p.r_mm.data(), p.value.data(), static_cast<int>(p.r_mm.size()), options);
      std::ostringstream out;
      out << name << ": " << fit.profile << " " << fit.report << " logE vs truth "
          << LogErrorAgainstTruth(fit.profile, p);
      std::printf("%s\n", out.str().c_str());
    }
    std::ostringstream out;
    out << p;
    std::printf("MakeStressProfile(%llu, %lld) = %s\n",
                static_cast<unsigned long long>(seed),
                static_cast<long long>(show),
                out.str().c_str());
    return 0;
  }
  const std::pair<const char*, FitSolver> solvers[] = {
      {"tiny_solver", FitSolver::kTinySolver},
      {"ceres_problem", FitSolver::kCeresProblem},
      {"variable_projection", FitSolver::kVariableProjection}};
  std::printf(
      "fit_stress_benchmark: %lld profiles of seed %llu from %lld, max_terms 3, budget %s, %d "
      "threads\n",
      static_cast<long long>(profiles),
      static_cast<unsigned long long>(seed),
      static_cast<long long>(first),
      budget.c_str(),
      threads);
  size_t bugs = 0;
  bool known = false;
  for (const auto& [name, s] : solvers) {
    if (solver != "all" && solver != name) continue;
    known = true;
    const Tally t = RunSolver(base, s, seed, first, profiles, threads, max_seconds, trace);
    Print(s, seed, t);
    bugs += t.bugs.size();
  }
  if (!known) {
    std::fprintf(stderr, "fit_stress_benchmark: unknown solver %s\n", solver.c_str());
    return 2;
  }
  return bugs == 0 ? 0 : 1;
}
