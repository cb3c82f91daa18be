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

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

# The layers, in link order (STYLE.md): model <- storage <- nodes <- graph <- apps; synth uses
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
