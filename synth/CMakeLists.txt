# synth/: the synthetic-data generators. For now the model-based profile set; the OpenVDB volumes
# and the Monte Carlo sweep simulation join it with `lucent synth`.
lucent_add_library(lucent_synth
  SRCS profile_set.cc
  DEPS lucent_model lucent_storage)

lucent_add_test(profile_set SRCS profile_set_test.cc DEPS lucent_synth)
