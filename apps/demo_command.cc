// `lucent demo`: today, the fit of the built-in synthetic profile set (synth/profile_set.h) with
// every model variant of the paper's Table 1 and the dipole baselines, and the table of mean
// logE (SPEC.md section 4) per variant and channel. Later issues grow it to synth -> fit ->
// report.

#include "apps/demo_command.h"

#include "model/dipole_fitter.h"
#include "model/error_metric.h"
#include "model/exp_fitter.h"
#include "synth/profile_set.h"

#include <nlohmann/json.hpp>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace lucent {
namespace {

// One row of the table: a model variant of the paper (or a dipole baseline).
struct Variant {
  std::string name;
  // Exponential fit options; unused for dipoles.
  ExpFitOptions exp;
  // True for a dipole baseline of the given model.
  bool dipole = false;
  DipoleModel dipole_model = DipoleModel::kJensen;
};

std::vector<Variant> Variants() {
  std::vector<Variant> v;
  for (int segments : {1, 4, 8})
    for (bool shared : {false, true}) {
      Variant x;
      x.name = (segments == 1 ? std::string("isotropic") : std::to_string(segments) + " segments") +
               (shared ? ", shared fall-off (Eq. 5)" : ", per channel (Eq. 3)");
      x.exp.max_terms = 3;
      x.exp.num_segments = segments;
      x.exp.shared_falloff = shared;
      v.push_back(x);
    }
  Variant jensen;
  jensen.name = "dipole (Jensen 2001), per channel";
  jensen.dipole = true;
  v.push_back(jensen);
  Variant better = jensen;
  better.name = "better dipole (d'Eon 2012), per channel";
  better.dipole_model = DipoleModel::kBetter;
  v.push_back(better);
  return v;
}

// The outcome of one variant over the whole set.
struct VariantResult {
  std::array<LogErrorSummary, 3> log_error;  // per channel, over lit points
  int failed = 0;
  double mean_terms = 0.0;
  double seconds = 0.0;
};

// Fits one lit point with one variant; returns logE per channel (NaN where the fit failed).
std::array<double, 3> FitPoint(const Variant& variant, const PointSamples& s, int* terms) {
  std::array<double, 3> out{NAN, NAN, NAN};
  *terms = 0;
  if (!variant.dipole) {
    const PointFit fit = FitPointModel(s, variant.exp);
    if (!fit.report.converged) return out;
    const std::vector<LogError> e = ComputeLogError(fit.model, s);
    for (int ch = 0; ch < 3; ++ch) out[ch] = e[ch].log_error;
    *terms = fit.report.num_terms;
    return out;
  }
  DipoleFitOptions options;
  options.model = variant.dipole_model;
  std::vector<double> value(s.size()), predicted(s.size());
  for (int ch = 0; ch < 3; ++ch) {
    for (int i = 0; i < s.size(); ++i) value[i] = s.value[3 * i + ch];
    const DipoleFit fit = FitDipole(s.r_mm.data(), value.data(), s.size(), options);
    if (!fit.report.converged) return {NAN, NAN, NAN};
    for (int i = 0; i < s.size(); ++i) predicted[i] = fit.Eval(s.r_mm[i]);
    out[ch] = ComputeLogError(predicted.data(), value.data(), s.size()).log_error;
  }
  *terms = 1;
  return out;
}

}  // namespace

int RunDemo(const DemoArgs& args) {
  std::unique_ptr<tbb::global_control> threads;
  if (args.threads > 0)
    threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                    args.threads);
  ProfileSetOptions set_options;
  set_options.seed = static_cast<uint64_t>(args.seed);
  set_options.points_x = set_options.points_y = args.points;
  std::string why;
  if (!set_options.Check(&why)) {
    std::fprintf(stderr, "lucent: error: demo: %s\n", why.c_str());
    return 2;
  }
  std::error_code ec;
  std::filesystem::create_directories(args.out_dir, ec);
  if (ec) {
    std::fprintf(stderr,
                 "lucent: error: demo: %s: cannot create directory: %s\n",
                 args.out_dir.c_str(),
                 ec.message().c_str());
    return 1;
  }

  const auto start = std::chrono::steady_clock::now();
  const std::vector<ProfileSetPoint> points = MakeProfileSet(set_options);
  size_t samples = 0;
  for (const auto& p : points) samples += p.samples.size();
  std::fprintf(stderr,
               "demo: built-in profile set: %zu lit points of %s with veins and anisotropy, "
               "%zu samples, %.0f %% noise\n",
               points.size(),
               set_options.medium.c_str(),
               samples,
               100 * set_options.noise);

  const std::vector<Variant> variants = Variants();
  std::vector<VariantResult> results(variants.size());
  for (size_t v = 0; v < variants.size(); ++v) {
    std::vector<std::array<double, 3>> errors(points.size());
    std::vector<int> terms(points.size());
    const auto t0 = std::chrono::steady_clock::now();
    tbb::parallel_for(size_t{0}, points.size(), [&](size_t i) {
      errors[i] = FitPoint(variants[v], points[i].samples, &terms[i]);
    });
    results[v].seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    for (size_t i = 0; i < points.size(); ++i) {
      if (std::isnan(errors[i][0])) ++results[v].failed;
      for (int ch = 0; ch < 3; ++ch) results[v].log_error[ch].Add(errors[i][ch]);
      results[v].mean_terms += terms[i];
    }
    results[v].mean_terms /= points.size();
    std::fprintf(
        stderr, "demo: fitted %-46s %6.2f s\n", variants[v].name.c_str(), results[v].seconds);
  }

  // The table in the form of the paper's Table 1: mean logE over lit points (0.04 ~ 4 %).
  std::printf(
      "\nMean reconstruction error logE (SPEC.md section 4; the paper's Table 1 reads "
      "so), %zu lit points\n\n",
      points.size());
  std::printf("| %-46s | %8s | %8s | %8s | %5s | %6s | %8s |\n",
              "model variant",
              "R",
              "G",
              "B",
              "n",
              "failed",
              "ms/point");
  std::printf("|%s|%s|%s|%s|%s|%s|%s|\n",
              std::string(48, '-').c_str(),
              std::string(10, '-').c_str(),
              std::string(10, '-').c_str(),
              std::string(10, '-').c_str(),
              std::string(7, '-').c_str(),
              std::string(8, '-').c_str(),
              std::string(10, '-').c_str());
  nlohmann::json table = nlohmann::json::array();
  for (size_t v = 0; v < variants.size(); ++v) {
    const VariantResult& r = results[v];
    std::printf("| %-46s | %8.4f | %8.4f | %8.4f | %5.2f | %6d | %8.2f |\n",
                variants[v].name.c_str(),
                r.log_error[0].mean(),
                r.log_error[1].mean(),
                r.log_error[2].mean(),
                r.mean_terms,
                r.failed,
                1e3 * r.seconds / points.size());
    table.push_back(
        {{"variant", variants[v].name},
         {"mean_log_error", {r.log_error[0].mean(), r.log_error[1].mean(), r.log_error[2].mean()}},
         {"channels", {"R", "G", "B"}},
         {"mean_terms", r.mean_terms},
         {"failed_points", r.failed},
         {"seconds", r.seconds}});
  }
  const double total =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const std::filesystem::path json_path = std::filesystem::path(args.out_dir) / "demo_table.json";
  const std::filesystem::path tmp_path = json_path.string() + ".tmp";
  {
    std::ofstream out(tmp_path);
    out << nlohmann::json{{"lit_points", points.size()},
                          {"samples", samples},
                          {"medium", set_options.medium},
                          {"noise", set_options.noise},
                          {"seed", args.seed},
                          {"variants", table}}
               .dump(2)
        << "\n";
    if (!out) {
      std::fprintf(stderr, "lucent: error: demo: %s: cannot write\n", tmp_path.c_str());
      return 1;
    }
  }
  std::filesystem::rename(tmp_path, json_path, ec);  // never a half-written table
  if (ec) {
    std::fprintf(stderr, "lucent: error: demo: %s: %s\n", json_path.c_str(), ec.message().c_str());
    return 1;
  }
  std::printf("\ndemo: %zu lit points x %zu variants in %.1f s; table in %s\n",
              points.size(),
              variants.size(),
              total,
              json_path.c_str());
  return 0;
}

}  // namespace lucent
