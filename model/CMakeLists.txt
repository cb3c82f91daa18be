# model/: pure math (Eigen and Ceres only).
lucent_add_library(lucent_model
  SRCS
    burley.cc
    dipole.cc
    dipole_fitter.cc
    error_metric.cc
    exp_batch.cc
    exp_fitter.cc
    exp_profile.cc
    exp_solve.cc
    exp_solve_backends.cc
    fit_report.cc
    mesh.cc
    texture.cc
  DEPS Ceres::ceres Eigen3::Eigen)

# Fixtures of the fitters' tests and benchmarks: sample layouts, the stress profiles, NIST data.
lucent_add_library(lucent_model_fixtures
  SRCS
    fit_fixtures.cc
    stress_profiles.cc
  DEPS lucent_model)

lucent_add_test(burley SRCS burley_test.cc DEPS lucent_model)
lucent_add_test(dipole SRCS dipole_test.cc DEPS lucent_model)
lucent_add_test(dipole_fitter SRCS dipole_fitter_test.cc DEPS lucent_model)
lucent_add_test(error_metric SRCS error_metric_test.cc DEPS lucent_model)
lucent_add_test(exp_fitter SRCS exp_fitter_test.cc DEPS lucent_model_fixtures)
lucent_add_test(exp_fitter_stress SRCS exp_fitter_stress_test.cc DEPS lucent_model_fixtures)
lucent_add_test(exp_profile SRCS exp_profile_test.cc DEPS lucent_model)
lucent_add_test(exp_solve_backends SRCS exp_solve_backends_test.cc DEPS lucent_model_fixtures)
lucent_add_test(mesh SRCS mesh_test.cc DEPS lucent_model)
lucent_add_test(nist_lanczos SRCS nist_lanczos_test.cc DEPS lucent_model_fixtures)
lucent_add_test(texture SRCS texture_test.cc DEPS lucent_model)

lucent_add_benchmark(fit_benchmark SRCS fit_benchmark.cc DEPS lucent_model_fixtures)
lucent_add_benchmark(fit_stress_benchmark SRCS fit_stress_benchmark.cc DEPS lucent_model_fixtures)
