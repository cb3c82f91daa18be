# apps/: the `lucent` binary. main.cc parses; one file per sub-command does the work
# (docs/architecture.md).
add_executable(lucent
  main.cc
  demo_cli.cc
  demo_command.cc
  unbuilt_commands.cc)
target_include_directories(lucent PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(lucent PRIVATE LUCENT_VERSION="${PROJECT_VERSION}")
target_link_libraries(lucent PRIVATE lucent_graph lucent_synth lucent_model CLI11::CLI11 TBB::tbb
  nlohmann_json::nlohmann_json)
