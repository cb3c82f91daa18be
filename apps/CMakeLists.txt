# apps/: the `lucent` binary. main.cc parses; one file per sub-command does the work
# (docs/architecture.md).
add_executable(lucent
  main.cc
  bench_cli.cc
  bench_command.cc
  demo_cli.cc
  demo_command.cc
  fit_cli.cc
  fit_command.cc
  render_cli.cc
  render_command.cc
  render_mesh.cc
  report_cli.cc
  report_command.cc
  report_mesh.cc
  synth_cli.cc
  synth_command.cc)
target_include_directories(lucent PRIVATE ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/generated)

# The built-in default scene, compiled in from its YAML file (re-generated when it changes).
set(_default_scene ${PROJECT_SOURCE_DIR}/configs/scenes/default.yaml)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${_default_scene})
file(READ ${_default_scene} LUCENT_DEFAULT_SCENE)
configure_file(default_scene.h.in ${CMAKE_CURRENT_BINARY_DIR}/generated/apps/default_scene.h @ONLY)
target_compile_definitions(lucent PRIVATE LUCENT_VERSION="${PROJECT_VERSION}")
target_link_libraries(lucent PRIVATE lucent_graph lucent_synth lucent_model CLI11::CLI11 TBB::tbb
  nlohmann_json::nlohmann_json OpenCV::imgcodecs)
