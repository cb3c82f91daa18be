# tests/: end-to-end runs of the `lucent` binary and shared fixtures; unit tests sit beside their
# sources. Each test gets LUCENT_BINARY (the built binary) in its environment.
add_library(lucent_test_run STATIC run_lucent.cc)
target_include_directories(lucent_test_run PUBLIC ${PROJECT_SOURCE_DIR})

lucent_add_test(cli SRCS cli_test.cc DEPS lucent_test_run)
target_compile_definitions(tests_cli PRIVATE LUCENT_EXPECTED_VERSION="${PROJECT_VERSION}")
add_dependencies(tests_cli lucent)

lucent_add_test(demo SRCS demo_test.cc DEPS lucent_test_run nlohmann_json::nlohmann_json)
add_dependencies(tests_demo lucent)
