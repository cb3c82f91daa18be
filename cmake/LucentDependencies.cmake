# Every dependency is a Debian package (scripts/setup.sh installs them); the calls and their
# order are the ones ../shared/DEPS.md measured to work.

# oneTBB must be found before OpenVDB, or TBBTargets.cmake fails on targets defined twice.
find_package(TBB 2021 CONFIG REQUIRED COMPONENTS tbb)
find_package(Eigen3 3.3 CONFIG REQUIRED)
find_package(Ceres 2.1 CONFIG REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C CXX HL)
find_package(OpenEXR 3 CONFIG REQUIRED)
find_package(yaml-cpp CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3.11 CONFIG REQUIRED)
find_package(fmt CONFIG REQUIRED)
find_package(spdlog CONFIG REQUIRED)

list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED COMPONENTS openvdb)
# FindOpenVDB leaves BUILD_SHARED_LIBS set to ON in the caller's scope.
unset(BUILD_SHARED_LIBS)
unset(BUILD_SHARED_LIBS CACHE)

# The single-module OpenCV -dev packages ship no CMake config: make the targets by hand.
foreach(_module core imgproc imgcodecs)
  find_library(LUCENT_OPENCV_${_module}_LIBRARY NAMES opencv_${_module} REQUIRED)
  add_library(OpenCV::${_module} UNKNOWN IMPORTED)
  set_target_properties(OpenCV::${_module} PROPERTIES
    IMPORTED_LOCATION "${LUCENT_OPENCV_${_module}_LIBRARY}"
    INTERFACE_INCLUDE_DIRECTORIES /usr/include/opencv4)
endforeach()
set_property(TARGET OpenCV::imgproc APPEND PROPERTY INTERFACE_LINK_LIBRARIES OpenCV::core)
set_property(TARGET OpenCV::imgcodecs APPEND PROPERTY INTERFACE_LINK_LIBRARIES OpenCV::imgproc)

if(LUCENT_BUILD_TESTS)
  find_package(GTest CONFIG REQUIRED)
endif()
if(LUCENT_BUILD_BENCHMARKS)
  find_package(benchmark CONFIG REQUIRED)
endif()
