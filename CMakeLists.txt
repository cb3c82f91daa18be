cmake_minimum_required(VERSION 3.25)
project(Lucent VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(LUCENT_BUILD_TESTS "Build the GoogleTest suites" ON)
option(LUCENT_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(LucentDependencies)
include(LucentHelpers)

if(LUCENT_BUILD_TESTS)
  enable_testing()
endif()

# -Wno-maybe-uninitialized: GCC 12 warns inside its own AVX-512 intrinsics that Eigen uses.
add_compile_options(-Wall -Wextra -Wno-unused-parameter -Wno-maybe-uninitialized)
# The fitters spend their time in Eigen's vectorised exp/log and small matrix products: AVX2 and
# FMA halve the cost of a fit (docs/performance.md). Lucent is built from source on the machine
# that runs it, so the default is to tune for that machine.
option(LUCENT_NATIVE_ARCH "Compile with -march=native" ON)
if(LUCENT_NATIVE_ARCH)
  add_compile_options(-march=native)
endif()

# The layers, in link order (docs/architecture.md): model <- storage <- nodes <- graph <- apps; synth uses
# model and storage.
add_subdirectory(model)
add_subdirectory(storage)
add_subdirectory(nodes)
add_subdirectory(graph)
add_subdirectory(synth)
add_subdirectory(apps)
if(LUCENT_BUILD_TESTS)
  add_subdirectory(tests)
endif()
