#include "nodes/fit_config.h"

#include "storage/errors.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <functional>

namespace lucent {
namespace {

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "no error";
}

TEST(FitConfig, DefaultsSpelledOutHaveTheDefaultFingerprint) {
  const std::string dir = std::string(std::getenv("LUCENT_SOURCE_DIR")) + "/configs/fit/";
  EXPECT_EQ(LoadFitConfig(dir + "default.yaml").CanonicalText(), FitConfig{}.CanonicalText());
  EXPECT_EQ(ParseFitConfig("fitting: {}\n", "x.yaml").CanonicalText(), FitConfig{}.CanonicalText());
  // The mesh preset is what a mesh sweep gets without --config.
  EXPECT_EQ(LoadFitConfig(dir + "mesh.yaml").CanonicalText(),
            MeshDefaultFitConfig().CanonicalText());
  EXPECT_EQ(ErrorOf([] { ParseFitConfig("mesh: {max_falloff_edges: 0}\n", "x.yaml"); }),
            "x.yaml: mesh: max_falloff_edges must be > 0 and finite");
}

TEST(FitConfig, TheBeamSigmaAndTheLeastReflectionAreKeysOfDetection) {
  EXPECT_EQ(ParseFitConfig("detection: {beam_sigma_px: 0.7}\n", "x.yaml").detection.beam_sigma_px,
            0.7);
  EXPECT_EQ(FitConfig{}.detection.beam_sigma_px, 0.0);  // estimated from the sweep
  EXPECT_EQ(ErrorOf([] { ParseFitConfig("detection: {beam_sigma_px: 9}\n", "x.yaml"); }),
            "x.yaml: detection: beam_sigma_px must be 0 (fitted) or in [0.25, 4]");
  // The least reflection of a spot (nodes/spot_detector.h, step 6): estimated by default.
  EXPECT_EQ(FitConfig{}.detection.min_reflection_flux, 0.0);
  EXPECT_EQ(ParseFitConfig("detection: {min_reflection_flux: -1}\n", "x.yaml")
                .detection.min_reflection_flux,
            -1.0);
  EXPECT_EQ(ErrorOf([] { ParseFitConfig("detection: {min_reflection_flux: -2}\n", "x.yaml"); }),
            "x.yaml: detection: min_reflection_flux must be 0 (estimated from the sweep), -1 "
            "(off) or > 0");
  // (The share rule it replaced is gone: its key is refused as unknown.)
  EXPECT_NE(ErrorOf([] { ParseFitConfig("detection: {reflection_share: -1}\n", "x.yaml"); })
                .find("reflection_share"),
            std::string::npos);
}

TEST(FitConfig, EveryPresetLoadsAndDiffersFromTheDefault) {
  const std::string dir = std::string(std::getenv("LUCENT_SOURCE_DIR")) + "/configs/fit/";
  int presets = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    SCOPED_TRACE(entry.path().string());
    const FitConfig config = LoadFitConfig(entry.path().string());
    EXPECT_FALSE(config.VariantSpecs().empty());
    if (entry.path().filename() != "default.yaml") {
      EXPECT_NE(config.CanonicalText(), FitConfig{}.CanonicalText());
    }
    ++presets;
  }
  EXPECT_GE(presets, 3);
}

TEST(FitConfig, KeysSetTheirFields) {
  const FitConfig c = ParseFitConfig(
      "variants: [seg8_shared]\nfitting: {max_terms: 2, solver: variable_projection, "
      "isotropy_test: false}\npipeline: {frames_in_flight: 3}\nbinning: {max_radius_mm: 4.5}\n",
      "c.yaml");
  EXPECT_EQ(c.variants, std::vector<std::string>{"seg8_shared"});
  EXPECT_EQ(c.fitting.exp.max_terms, 2);
  EXPECT_EQ(c.fitting.exp.solver, FitSolver::kVariableProjection);
  EXPECT_FALSE(c.fitting.isotropy_test);
  EXPECT_EQ(c.pipeline.frames_in_flight, 3);
  EXPECT_EQ(c.binning.max_radius_mm, 4.5);
  EXPECT_EQ(c.VariantSpecs()[0].max_terms, 2);
  EXPECT_NE(c.CanonicalText().find("fitting.solver: variable_projection"), std::string::npos);
}

TEST(FitConfig, SampleBudgetKeys) {
  const FitConfig c = ParseFitConfig(
      "fitting: {sample_budget: subsample, max_samples: 100, radial_bins: 32, "
      "wedge_restart_fraction: 0.01}\n",
      "c.yaml");
  EXPECT_EQ(c.fitting.exp.sample_budget, SampleBudget::kSubsample);
  EXPECT_EQ(c.fitting.exp.max_samples, 100);
  EXPECT_EQ(c.fitting.exp.radial_bins, 32);
  EXPECT_EQ(c.fitting.exp.wedge_restart_fraction, 0.01);
  EXPECT_NE(c.CanonicalText().find("fitting.sample_budget: subsample"), std::string::npos);
  // The budget changes the fit, so it changes the run's fingerprint.
  EXPECT_NE(c.CanonicalText(), FitConfig{}.CanonicalText());
  EXPECT_EQ(ErrorOf([] { ParseFitConfig("fitting: {sample_budget: half}\n", "f.yaml"); }),
            "f.yaml: key 'fitting.sample_budget': unknown sample budget 'half' (known: all, "
            "radial_bins, subsample)");
  EXPECT_EQ(ErrorOf([] { ParseFitConfig("fitting: {radial_bins: 2}\n", "f.yaml"); }),
            "f.yaml: fitting: radial_bins must be in 4..100000");
}

TEST(FitConfig, BadKeysAndValuesAreConfigErrorsNamingTheKey) {
  EXPECT_EQ(ErrorOf([] { ParseFitConfig("fitting: {max_trems: 2}\n", "f.yaml"); }),
            "f.yaml: key 'fitting.max_trems': unknown key");
  EXPECT_EQ(ErrorOf([] { ParseFitConfig("speed: fast\n", "f.yaml"); }),
            "f.yaml: key 'speed': unknown key");
  EXPECT_EQ(ErrorOf([] { ParseFitConfig("fitting: {max_terms: three}\n", "f.yaml"); }),
            "f.yaml: key 'fitting.max_terms': expected an integer, got 'three'");
  EXPECT_EQ(ErrorOf([] { ParseFitConfig("fitting: {max_terms: 9}\n", "f.yaml"); }),
            "f.yaml: fitting: max_terms must be in 1..4");
  EXPECT_EQ(ErrorOf([] { ParseFitConfig("fitting: {solver: newton}\n", "f.yaml"); }),
            "f.yaml: key 'fitting.solver': unknown solver 'newton' (known: tiny_solver, "
            "ceres_problem, variable_projection)");
  EXPECT_EQ(ErrorOf([] { ParseFitConfig("variants: [iso_shared, iso_shared]\n", "f.yaml"); }),
            "f.yaml: variants: 'iso_shared' is listed twice");
  EXPECT_NE(ErrorOf([] {
              ParseFitConfig("variants: [seg16]\n", "f.yaml");
            }).find("f.yaml: variants: unknown model variant 'seg16'"),
            std::string::npos);
  EXPECT_EQ(ErrorOf([] { ParseFitConfig("variants: []\n", "f.yaml"); }),
            "f.yaml: variants: at least one model variant is needed");
  EXPECT_EQ(ErrorOf([] { ParseFitConfig("pipeline: {frames_in_flight: 0}\n", "f.yaml"); }),
            "f.yaml: pipeline.frames_in_flight must be in 1..1024");
  EXPECT_EQ(ErrorOf([] { LoadFitConfig("/nonexistent.yaml"); }),
            "/nonexistent.yaml: cannot be read");
}

}  // namespace
}  // namespace lucent
