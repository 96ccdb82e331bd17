cmake_minimum_required(VERSION 3.25)
project(speechmesh VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SPEECHMESH_BUILD_TESTS "Build the GoogleTest suite" ON)
option(SPEECHMESH_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(SPEECHMESH_WERROR "Treat warnings as errors" OFF)

add_compile_options(-Wall -Wextra -Wpedantic)
if(SPEECHMESH_WERROR)
  add_compile_options(-Werror)
endif()

find_package(PkgConfig REQUIRED)
pkg_check_modules(SNDFILE REQUIRED IMPORTED_TARGET sndfile)
pkg_check_modules(SAMPLERATE REQUIRED IMPORTED_TARGET samplerate)
pkg_check_modules(KISSFFT REQUIRED IMPORTED_TARGET kissfft-float)
pkg_check_modules(ESPEAK REQUIRED IMPORTED_TARGET espeak-ng)
pkg_check_modules(LIBARCHIVE REQUIRED IMPORTED_TARGET libarchive)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(TinyGLTF REQUIRED)

# Where the installed default configuration (phoneme inventory, symbol maps) lives; programs also look
# next to the source tree so that a build directory works without installing.
set(SPEECHMESH_CONFIG_DIR "${CMAKE_CURRENT_SOURCE_DIR}/config")

add_subdirectory(core)
add_subdirectory(tools)

if(SPEECHMESH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SPEECHMESH_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
