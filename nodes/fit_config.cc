#include "nodes/fit_config.h"

#include "storage/errors.h"
#include "storage/yaml_config.h"

#include <cmath>
#include <cstdio>
#include <set>
#include <variant>

namespace lucent {
namespace {

// One config key and the Options field it sets.
struct Field {
  const char* key;
  std::variant<double*, int*, bool*> value;
};

struct Section {
  const char* name;
  std::vector<Field> fields;
};

// The table behind parsing and the canonical text: one entry per configurable field.
std::vector<Section> Sections(FitConfig& c) {
  SpotDetectorOptions& d = c.detection;
  ExpFitOptions& e = c.fitting.exp;
  return {
      {"detection",
       {{"min_snr", &d.min_snr},
        {"second_spot_ratio", &d.second_spot_ratio},
        {"second_spot_snr", &d.second_spot_snr},
        {"second_spot_dip", &d.second_spot_dip},
        {"min_spot_area_px", &d.min_spot_area_px},
        {"max_saturated_area_px", &d.max_saturated_area_px},
        {"max_saturated_elongation", &d.max_saturated_elongation},
        {"max_bad_pixel_fraction", &d.max_bad_pixel_fraction},
        {"window_sigma_px", &d.window_sigma_px},
        {"beam_sigma_px", &d.beam_sigma_px},
        {"min_reflection_flux", &d.min_reflection_flux},
        {"max_iterations", &d.max_iterations},
        {"tolerance_px", &d.tolerance_px}}},
      {"noise",
       {{"min_distance_px", &c.noise.min_distance_px},
        {"max_samples_per_frame", &c.noise.max_samples_per_frame},
        {"max_frames", &c.noise.max_frames}}},
      {"binning",
       {{"noise_threshold", &c.binning.noise_threshold},
        {"max_radius_px", &c.binning.max_radius_px},
        {"max_radius_mm", &c.binning.max_radius_mm},
        {"exclude_lit_pixel", &c.binning.exclude_lit_pixel},
        {"cut_at_reach", &c.binning.cut_at_reach}}},
      {"fitting",
       {{"max_terms", &e.max_terms},
        {"max_iterations", &e.max_iterations},
        {"function_tolerance", &e.function_tolerance},
        {"gradient_tolerance", &e.gradient_tolerance},
        {"parameter_tolerance", &e.parameter_tolerance},
        {"stall_iterations", &e.stall_iterations},
        {"stall_tolerance", &e.stall_tolerance},
        {"polish_iterations", &e.polish_iterations},
        {"min_falloff_ratio", &e.min_falloff_ratio},
        {"min_decay", &e.min_decay},
        {"min_term_fraction", &e.min_term_fraction},
        {"min_term_samples", &e.min_term_samples},
        {"shared_every_channel", &e.shared_every_channel},
        {"outlier_sigmas", &e.outlier_sigmas},
        {"min_outlier_log_error", &e.min_outlier_log_error},
        {"max_outlier_fraction", &e.max_outlier_fraction},
        {"segment_sweeps", &e.segment_sweeps},
        {"wedge_restart_fraction", &e.wedge_restart_fraction},
        {"radial_bins", &e.radial_bins},
        {"max_samples", &e.max_samples},
        {"merge_identical_channels", &c.fitting.merge_identical_channels},
        {"isotropy_test", &c.fitting.isotropy_test},
        {"isotropy_z", &c.fitting.isotropy_z}}},
      {"dipole",
       {{"eta", &c.fitting.dipole.eta},
        {"max_iterations", &c.fitting.dipole.max_iterations},
        {"init_grid_size", &c.fitting.dipole.init_grid_size},
        {"init_max_samples", &c.fitting.dipole.init_max_samples},
        {"radial_bins", &c.fitting.dipole.radial_bins}}},
      {"texture",
       {{"min_noise_multiple", &c.texture.min_noise_multiple},
        {"max_saturation_fraction", &c.texture.max_saturation_fraction},
        {"min_radius_px", &c.texture.min_radius_px}}},
      {"mesh",
       {{"max_falloff_edges", &c.mesh.max_falloff_edges},
        {"max_log_error", &c.mesh.max_log_error}}},
      {"pipeline",
       {{"frames_in_flight", &c.pipeline.frames_in_flight},
        {"threads", &c.pipeline.threads},
        {"commit_every", &c.pipeline.commit_every}}},
  };
}

constexpr std::pair<const char*, FitSolver> kSolvers[] = {
    {"tiny_solver", FitSolver::kTinySolver},
    {"ceres_problem", FitSolver::kCeresProblem},
    {"variable_projection", FitSolver::kVariableProjection},
};

const char* SolverKey(FitSolver solver) {
  for (const auto& [key, s] : kSolvers)
    if (s == solver) return key;
  return "tiny_solver";
}

constexpr std::pair<const char*, SampleBudget> kBudgets[] = {
    {"all", SampleBudget::kAll},
    {"radial_bins", SampleBudget::kRadialBins},
    {"subsample", SampleBudget::kSubsample},
};

const char* BudgetKey(SampleBudget budget) {
  for (const auto& [key, b] : kBudgets)
    if (b == budget) return key;
  return "all";
}

std::string Format(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

}  // namespace

bool TextureStageOptions::Check(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(min_noise_multiple >= 0.0 && std::isfinite(min_noise_multiple)))
    return fail("texture.min_noise_multiple must be a number >= 0");
  if (!(max_saturation_fraction > 0.0 && max_saturation_fraction <= 1.0))
    return fail("texture.max_saturation_fraction must be in (0, 1]");
  if (!(min_radius_px >= 0.0 && std::isfinite(min_radius_px)))
    return fail("texture.min_radius_px must be a number >= 0");
  return true;
}

bool PipelineOptions::Check(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (frames_in_flight < 1 || frames_in_flight > 1024)
    return fail("pipeline.frames_in_flight must be in 1..1024");
  if (threads < 0 || threads > 1024) return fail("pipeline.threads must be in 0..1024");
  if (commit_every < 1) return fail("pipeline.commit_every must be at least 1");
  return true;
}

std::vector<VariantSpec> FitConfig::VariantSpecs() const {
  std::vector<VariantSpec> specs;
  for (const std::string& name : variants)
    specs.push_back(ParseVariantName(name, fitting.exp.max_terms));
  return specs;
}

std::string FitConfig::CanonicalText() const {
  FitConfig copy = *this;
  std::string text = "variants:";
  for (const std::string& v : variants) text += " " + v;
  text += "\n";
  for (const Section& section : Sections(copy)) {
    for (const Field& f : section.fields) {
      text += std::string(section.name) + "." + f.key + ": ";
      if (auto* d = std::get_if<double*>(&f.value)) text += Format(**d);
      if (auto* i = std::get_if<int*>(&f.value)) text += std::to_string(**i);
      if (auto* b = std::get_if<bool*>(&f.value)) text += **b ? "true" : "false";
      text += "\n";
    }
    if (std::string(section.name) == "fitting") {
      text += std::string("fitting.solver: ") + SolverKey(fitting.exp.solver) + "\n";
      text += std::string("fitting.sample_budget: ") + BudgetKey(fitting.exp.sample_budget) + "\n";
    }
  }
  return text;
}

bool FitConfig::Check(std::string* why) const {
  if (variants.empty()) {
    if (why) *why = "variants: at least one model variant is needed";
    return false;
  }
  std::set<std::string> seen;
  for (const std::string& v : variants) {
    try {
      ParseVariantName(v, fitting.exp.max_terms);
    } catch (const ConfigError& e) {
      if (why) *why = std::string("variants: ") + e.what();
      return false;
    }
    if (!seen.insert(v).second) {
      if (why) *why = "variants: '" + v + "' is listed twice";
      return false;
    }
  }
  std::string inner;
  // The sweep-dependent fields (noise floor, saturation, pitch) are checked once they are set.
  SpotDetectorOptions detection_check = detection;
  if (!detection_check.Check(&inner)) {
    if (why) *why = "detection: " + inner;
    return false;
  }
  if (!noise.Check(&inner)) {
    if (why) *why = "noise: " + inner;
    return false;
  }
  if (!binning.Check(&inner)) {
    if (why) *why = "binning: " + inner;
    return false;
  }
  if (!fitting.Check(&inner)) {
    if (why) *why = inner;
    return false;
  }
  if (!texture.Check(why)) return false;
  if (!mesh.Check(&inner)) {
    if (why) *why = "mesh: " + inner;
    return false;
  }
  if (!pipeline.Check(why)) return false;
  return true;
}

namespace {

FitConfig Parse(const YamlMap& map) {
  FitConfig config;
  map.Get("variants", &config.variants);
  for (const Section& section : Sections(config)) {
    YamlMap sub;
    if (!map.Get(section.name, &sub)) continue;
    for (const Field& f : section.fields) {
      if (auto* d = std::get_if<double*>(&f.value)) sub.Get(f.key, *d);
      if (auto* i = std::get_if<int*>(&f.value)) sub.Get(f.key, *i);
      if (auto* b = std::get_if<bool*>(&f.value)) sub.Get(f.key, *b);
    }
    if (std::string(section.name) == "fitting") {
      std::string solver;
      if (sub.Get("solver", &solver)) {
        bool known = false;
        for (const auto& [key, s] : kSolvers) {
          if (solver == key) {
            config.fitting.exp.solver = s;
            known = true;
          }
        }
        if (!known)
          sub.Fail("solver",
                   "unknown solver '" + solver +
                       "' (known: tiny_solver, ceres_problem, variable_projection)");
      }
      std::string budget;
      if (sub.Get("sample_budget", &budget)) {
        bool known = false;
        for (const auto& [key, b] : kBudgets) {
          if (budget == key) {
            config.fitting.exp.sample_budget = b;
            known = true;
          }
        }
        if (!known)
          sub.Fail("sample_budget",
                   "unknown sample budget '" + budget + "' (known: all, radial_bins, subsample)");
      }
    }
  }
  map.CheckAllUsed();
  std::string why;
  if (!config.Check(&why)) throw ConfigError(map.where() + ": " + why);
  return config;
}

}  // namespace

FitConfig MeshDefaultFitConfig() {
  FitConfig config;
  config.variants = {"iso_shared", "iso_channel", "seg8_shared", "dipole_jensen"};
  config.binning.noise_threshold = kMeshNoiseThreshold;
  return config;
}

FitConfig LoadFitConfig(const std::string& path) { return Parse(YamlMap::LoadFile(path)); }

FitConfig ParseFitConfig(const std::string& text, const std::string& where) {
  return Parse(YamlMap::FromString(text, where));
}

}  // namespace lucent
