# Two helpers keep the per-folder CMakeLists short (after COLMAP's cmake/CMakeHelper.cmake).

# lucent_add_library(NAME SRCS a.cc b.cc DEPS target...)
# One static library per layer folder; DEPS are its public link dependencies, which is how the
# layer arrows of STYLE.md are enforced.
function(lucent_add_library name)
  cmake_parse_arguments(ARG "" "" "SRCS;DEPS" ${ARGN})
  add_library(${name} STATIC ${ARG_SRCS})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PUBLIC ${ARG_DEPS})
endfunction()

# lucent_add_test(NAME SRCS a_test.cc DEPS target...)
# A GoogleTest executable registered with ctest as FOLDER/NAME so that `ctest -R model/` works.
function(lucent_add_test name)
  if(NOT LUCENT_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "" "" "SRCS;DEPS;LABELS" ${ARGN})
  get_filename_component(_folder ${CMAKE_CURRENT_SOURCE_DIR} NAME)
  set(_target ${_folder}_${name})
  add_executable(${_target} ${ARG_SRCS})
  target_link_libraries(${_target} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gmock GTest::gtest_main)
  add_test(NAME ${_folder}/${name} COMMAND ${_target})
  set_tests_properties(${_folder}/${name} PROPERTIES
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
    ENVIRONMENT "LUCENT_BINARY=$<TARGET_FILE:lucent>;LUCENT_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  if(ARG_LABELS)
    set_tests_properties(${_folder}/${name} PROPERTIES LABELS "${ARG_LABELS}")
  endif()
endfunction()

# lucent_add_benchmark(NAME SRCS a_benchmark.cc DEPS target...)
# A Google Benchmark program; never registered with ctest (timings are not tests).
function(lucent_add_benchmark name)
  if(NOT LUCENT_BUILD_BENCHMARKS)
    return()
  endif()
  cmake_parse_arguments(ARG "" "" "SRCS;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SRCS})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} benchmark::benchmark)
endfunction()
