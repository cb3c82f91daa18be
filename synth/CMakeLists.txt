# synth/: the synthetic-data generators. For now the model-based profile set; the OpenVDB volumes
# and the Monte Carlo sweep simulation join it with `lucent synth`.
lucent_add_library(lucent_synth
  SRCS profile_set.cc volume.cc transport.cc camera.cc sweep_plan.cc sweep_writer.cc scene.cc
    truth.cc level_set.cc mesh_transport.cc mesh_scene.cc staged_directory.cc analytic_material.cc
    analytic_scene.cc
  DEPS lucent_model lucent_storage)
target_link_libraries(lucent_synth PRIVATE OpenVDB::openvdb TBB::tbb)

lucent_add_test(profile_set SRCS profile_set_test.cc DEPS lucent_synth)
lucent_add_test(volume SRCS volume_test.cc DEPS lucent_synth)
lucent_add_test(transport SRCS transport_test.cc DEPS lucent_synth)
lucent_add_benchmark(transport_benchmark SRCS transport_benchmark.cc
  DEPS lucent_synth OpenVDB::openvdb)
lucent_add_test(camera SRCS camera_test.cc DEPS lucent_synth)
lucent_add_test(sweep_plan SRCS sweep_plan_test.cc DEPS lucent_synth)
lucent_add_test(sweep_writer SRCS sweep_writer_test.cc DEPS lucent_synth)
lucent_add_test(scene SRCS scene_test.cc DEPS lucent_synth)
lucent_add_test(scene_configs SRCS scene_configs_test.cc DEPS lucent_synth)
lucent_add_test(truth SRCS truth_test.cc DEPS lucent_synth lucent_storage)
lucent_add_test(level_set SRCS level_set_test.cc DEPS lucent_synth)
lucent_add_test(mesh_transport SRCS mesh_transport_test.cc DEPS lucent_synth)
lucent_add_test(mesh_scene SRCS mesh_scene_test.cc DEPS lucent_synth lucent_storage)
lucent_add_benchmark(mesh_transport_benchmark SRCS mesh_transport_benchmark.cc DEPS lucent_synth)
lucent_add_test(analytic_material SRCS analytic_material_test.cc DEPS lucent_synth)
lucent_add_test(analytic_scene SRCS analytic_scene_test.cc DEPS lucent_synth lucent_storage)
