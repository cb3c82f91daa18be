# tests/: end-to-end runs of the `lucent` binary and shared fixtures; unit tests sit beside their
# sources. Each test gets LUCENT_BINARY (the built binary) in its environment.
add_library(lucent_test_run STATIC run_lucent.cc)
target_include_directories(lucent_test_run PUBLIC ${PROJECT_SOURCE_DIR})

# Scenes of the source tree with another field size and seed (yaml-cpp).
add_library(lucent_test_scenes STATIC scene_fixture.cc)
target_include_directories(lucent_test_scenes PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(lucent_test_scenes PUBLIC yaml-cpp)

lucent_add_test(cli SRCS cli_test.cc DEPS lucent_test_run)
target_compile_definitions(tests_cli PRIVATE LUCENT_EXPECTED_VERSION="${PROJECT_VERSION}")
add_dependencies(tests_cli lucent)

lucent_add_test(demo SRCS demo_test.cc DEPS lucent_test_run nlohmann_json::nlohmann_json)
add_dependencies(tests_demo lucent)

lucent_add_test(fit_resume SRCS fit_resume_test.cc DEPS lucent_test_sweeps lucent_test_run)
add_dependencies(tests_fit_resume lucent)

lucent_add_test(fit_memory SRCS fit_memory_test.cc DEPS lucent_test_sweeps lucent_test_run)
add_dependencies(tests_fit_memory lucent)

# Sweeps of the test generator (synth/sweep_writer.h with nodes/test_frames.h glow) and twins.
add_library(lucent_test_sweeps STATIC sweep_fixture.cc)
target_include_directories(lucent_test_sweeps PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(lucent_test_sweeps PUBLIC lucent_synth lucent_nodes_fixtures)

lucent_add_test(fit_pipeline SRCS fit_pipeline_test.cc
  DEPS lucent_test_sweeps lucent_test_run lucent_graph)
add_dependencies(tests_fit_pipeline lucent)
set_tests_properties(tests/fit_pipeline PROPERTIES TIMEOUT 300)

lucent_add_test(fit_bad_input SRCS fit_bad_input_test.cc DEPS lucent_test_sweeps lucent_test_run)
add_dependencies(tests_fit_bad_input lucent)
set_tests_properties(tests/fit_bad_input PROPERTIES TIMEOUT 300)

lucent_add_test(report SRCS report_test.cc
  DEPS lucent_test_sweeps lucent_test_run nlohmann_json::nlohmann_json OpenCV::imgcodecs)
add_dependencies(tests_report lucent)
set_tests_properties(tests/report PROPERTIES TIMEOUT 300)

lucent_add_test(render_cli SRCS render_cli_test.cc DEPS lucent_test_sweeps lucent_test_run)
add_dependencies(tests_render_cli lucent)

lucent_add_test(bench SRCS bench_test.cc DEPS lucent_test_run)
add_dependencies(tests_bench lucent)
set_tests_properties(tests/bench PROPERTIES TIMEOUT 300)

lucent_add_test(adversarial SRCS adversarial_test.cc DEPS lucent_test_sweeps lucent_test_run)
add_dependencies(tests_adversarial lucent)
set_tests_properties(tests/adversarial PROPERTIES TIMEOUT 300)

lucent_add_test(synth_render SRCS synth_render_test.cc
  DEPS lucent_test_sweeps lucent_test_run nlohmann_json::nlohmann_json)
add_dependencies(tests_synth_render lucent)
set_tests_properties(tests/synth_render PROPERTIES TIMEOUT 300)

# The spot detector's accuracy against truth/spots.csv on whole sweeps (docs/performance.md).
lucent_add_benchmark(spot_accuracy_benchmark SRCS spot_accuracy_benchmark.cc DEPS lucent_test_sweeps)

lucent_add_test(mesh_render_cli SRCS mesh_render_cli_test.cc
  DEPS lucent_test_sweeps lucent_test_run lucent_graph nlohmann_json::nlohmann_json)
add_dependencies(tests_mesh_render_cli lucent)

lucent_add_test(mesh_bad_input SRCS mesh_bad_input_test.cc
  DEPS lucent_test_run lucent_nodes_fixtures lucent_storage)
add_dependencies(tests_mesh_bad_input lucent)
set_tests_properties(tests/mesh_bad_input PROPERTIES TIMEOUT 300)

lucent_add_test(mesh_pipeline SRCS mesh_pipeline_test.cc
  DEPS lucent_test_run lucent_storage nlohmann_json::nlohmann_json)
add_dependencies(tests_mesh_pipeline lucent)
set_tests_properties(tests/mesh_pipeline PROPERTIES TIMEOUT 600)

# Lucent against scripts/scipy_fit.py --sweep on held-out spots (needs python3 with numpy/scipy).
lucent_add_test(spot_accuracy SRCS spot_accuracy_test.cc
  DEPS lucent_test_sweeps lucent_test_run lucent_test_scenes lucent_storage)
add_dependencies(tests_spot_accuracy lucent)
set_tests_properties(tests/spot_accuracy PROPERTIES TIMEOUT 600)

lucent_add_test(scipy_baseline SRCS scipy_baseline_test.cc
  DEPS lucent_test_run lucent_test_scenes lucent_storage nlohmann_json::nlohmann_json
  OpenEXR::OpenEXR)
add_dependencies(tests_scipy_baseline lucent)
set_tests_properties(tests/scipy_baseline PROPERTIES TIMEOUT 900)
