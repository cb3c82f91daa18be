# model/: pure math (Eigen and Ceres only).
lucent_add_library(lucent_model
  SRCS
    exp_profile.cc
    fit_report.cc
  DEPS Ceres::ceres Eigen3::Eigen)

lucent_add_test(exp_profile SRCS exp_profile_test.cc DEPS lucent_model)
