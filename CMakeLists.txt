# tissue-scan: autonomous ultrasound tissue scanning under free-form motion on the dVRK.
cmake_minimum_required(VERSION 3.25)
project(tissue-scan VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Autonomous tissue scanning with a pick-up ultrasound probe on the dVRK")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Every executable (the CLI, tests, benchmarks) lands in <build>/bin.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(TS_BUILD_TESTS "Build the Catch2 test suite" ON)
option(TS_BUILD_PERF "Build the benchmarks in perf/" ON)
option(TS_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(TS_BUILD_FUZZ "Build the libFuzzer targets (clang only; see scripts/fuzz.sh)" OFF)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(TsCompileOptions)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d features2d video tracking highgui)
find_package(hwy REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

# Version and build facts shown by `tissue-scan --version` and recorded in every run's JSON.
execute_process(COMMAND git -C ${CMAKE_CURRENT_SOURCE_DIR} describe --always --dirty
                OUTPUT_VARIABLE TS_GIT_DESCRIBE OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT TS_GIT_DESCRIBE)
  set(TS_GIT_DESCRIBE "unknown")
endif()

# Layering (docs/ARCHITECTURE.md): kernels <- io <- firmware_bridge <- hal <- control <- apps.
add_subdirectory(kernels)
add_subdirectory(io)
add_subdirectory(firmware_bridge)
add_subdirectory(hal)
add_subdirectory(control)
add_subdirectory(apps)

if(TS_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(TS_BUILD_PERF)
  add_subdirectory(perf)
endif()

include(TsFormat)
