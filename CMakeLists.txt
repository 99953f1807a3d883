cmake_minimum_required(VERSION 3.25)
project(gpsfarm VERSION 0.1.0 LANGUAGES CXX)

# gpsfarm: MD-GPS with demonstrations for quadcopter control, run as sweeps over a farm of workers.
# Layout: one folder = one library target (gps::<name>); see README.md for the map.

option(GPS_BUILD_TESTS "Build the GoogleTest suites" ON)
option(GPS_BUILD_BENCHMARKS "Build the benchmark programs" ON)
option(GPS_WERROR "Treat compiler warnings as errors" OFF)
# libFuzzer targets in tests/fuzz (clang only): every target of the build is compiled with coverage
# instrumentation, AddressSanitizer and UBSan. scripts/fuzz.sh configures such a build in build-fuzz/.
option(GPS_FUZZ "Build the libFuzzer targets (clang, ASan, UBSan)" OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Protobuf REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(YAMLCPP REQUIRED IMPORTED_TARGET yaml-cpp)
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)
find_package(CLI11 CONFIG REQUIRED)
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)

# Warnings for every project target; dependencies' headers are SYSTEM includes and stay quiet.
add_library(gps_warnings INTERFACE)
target_compile_options(gps_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor
                                              -Wcast-align -Wunused -Woverloaded-virtual)
if(GPS_WERROR)
  target_compile_options(gps_warnings INTERFACE -Werror)
endif()
add_library(gps::warnings ALIAS gps_warnings)

if(GPS_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "GPS_FUZZ needs clang (CMAKE_CXX_COMPILER=clang++): libFuzzer is part of it")
  endif()
  # UB aborts instead of printing and going on, so that the fuzzer records it as a crash.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# gps_add_library(NAME SOURCES ... DEPS ...): one library per folder, public headers in include/.
function(gps_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(gps_${name} ${ARG_SOURCES})
  add_library(gps::${name} ALIAS gps_${name})
  target_include_directories(gps_${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(gps_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE gps::warnings ${ARG_PRIVATE_DEPS})
endfunction()

if(GPS_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  find_package(nlohmann_json REQUIRED)  # reference test data (tests/data/reference)
  include(GoogleTest)
endif()

add_subdirectory(proto)
add_subdirectory(common)
add_subdirectory(worker)
add_subdirectory(coordinator)
add_subdirectory(app)

if(GPS_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(GPS_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
