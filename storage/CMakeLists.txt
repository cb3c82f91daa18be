# storage/: every file format behind a small typed API (docs/architecture.md): YAML configs, EXR frames, the
# sweep manifest, the HDF5 run file, VDB volumes. Heavy headers (OpenVDB, HDF5) stay inside the
# .cc files.
lucent_add_library(lucent_storage
  SRCS yaml_config.cc exr_io.cc sweep_manifest.cc vdb_volume.cc run_file.cc spots_csv.cc ply.cc mesh_sweep.cc
  DEPS lucent_model)
target_link_libraries(lucent_storage PRIVATE yaml-cpp OpenEXR::OpenEXR)
target_link_libraries(lucent_storage PRIVATE OpenVDB::openvdb)
target_link_libraries(lucent_storage PRIVATE hdf5::hdf5)

lucent_add_test(yaml_config SRCS yaml_config_test.cc DEPS lucent_storage)
lucent_add_test(exr_io SRCS exr_io_test.cc DEPS lucent_storage OpenEXR::OpenEXR)
lucent_add_test(sweep_manifest SRCS sweep_manifest_test.cc DEPS lucent_storage)
lucent_add_test(run_file SRCS run_file_test.cc DEPS lucent_storage hdf5::hdf5)
lucent_add_test(run_file_crash SRCS run_file_crash_test.cc DEPS lucent_storage hdf5::hdf5)
lucent_add_test(spots_csv SRCS spots_csv_test.cc DEPS lucent_storage)
lucent_add_test(ply SRCS ply_test.cc DEPS lucent_storage)
lucent_add_test(mesh_sweep SRCS mesh_sweep_test.cc DEPS lucent_storage)
