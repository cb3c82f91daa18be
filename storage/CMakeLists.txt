# storage/: every file format behind a small typed API (STYLE.md): YAML configs, EXR frames, the
# sweep manifest, the HDF5 run file, VDB volumes. Heavy headers (OpenVDB, HDF5) stay inside the
# .cc files.
lucent_add_library(lucent_storage
  SRCS yaml_config.cc
  DEPS lucent_model)
target_link_libraries(lucent_storage PRIVATE yaml-cpp)

lucent_add_test(yaml_config SRCS yaml_config_test.cc DEPS lucent_storage)
