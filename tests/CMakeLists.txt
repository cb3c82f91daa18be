# tests/: end-to-end runs of the `lucent` binary and shared fixtures; unit tests sit beside their
# sources. Each test gets LUCENT_BINARY (the built binary) in its environment.
lucent_add_test(cli SRCS cli_test.cc)
target_compile_definitions(tests_cli PRIVATE LUCENT_EXPECTED_VERSION="${PROJECT_VERSION}")
add_dependencies(tests_cli lucent)
