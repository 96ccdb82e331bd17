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
option(SPEECHMESH_FUZZ "Build the fuzz targets as libFuzzer binaries (clang)" OFF)
option(SPEECHMESH_FUZZ_REPLAY "Build the fuzz targets' replay drivers and their CTest replays of the corpora" ON)
option(SPEECHMESH_BROWSER_TESTS "Build the tests that run node and chromium (the glTF validator, the viewer)" ON)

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
# PocketSphinx 5prealpha (libpocketsphinx-dev, libsphinxbase-dev): its .pc names an include folder Debian does
# not ship (/usr/include/sphinxbase), so its headers and libraries are found one by one.
find_path(SPEECHMESH_POCKETSPHINX_INCLUDE pocketsphinx.h PATH_SUFFIXES pocketsphinx REQUIRED)
find_path(SPEECHMESH_SPHINXBASE_INCLUDE cmd_ln.h PATH_SUFFIXES sphinxbase ${CMAKE_LIBRARY_ARCHITECTURE}/sphinxbase
          REQUIRED)
find_library(SPEECHMESH_LIB_pocketsphinx NAMES pocketsphinx REQUIRED)
find_library(SPEECHMESH_LIB_sphinxbase NAMES sphinxbase REQUIRED)
# flite 2.2 (Debian's flite1-dev) has no pkg-config file: its libraries one by one, voices first.
set(SPEECHMESH_FLITE_LIBS "")
foreach(lib flite_cmu_us_slt flite_cmu_us_rms flite_cmu_us_awb flite_cmu_us_kal16 flite_cmu_us_kal
            flite_usenglish flite_cmulex flite)
  find_library(SPEECHMESH_LIB_${lib} NAMES ${lib} REQUIRED)
  list(APPEND SPEECHMESH_FLITE_LIBS ${SPEECHMESH_LIB_${lib}})
endforeach()
find_path(SPEECHMESH_FLITE_INCLUDE flite/flite.h REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(TinyGLTF REQUIRED)
pkg_check_modules(ZMQ REQUIRED IMPORTED_TARGET libzmq)
pkg_check_modules(PORTAUDIO REQUIRED IMPORTED_TARGET portaudio-2.0)
pkg_check_modules(LIBLO REQUIRED IMPORTED_TARGET liblo)  # OSC, for the VMC bridge
find_package(cppzmq REQUIRED)
find_package(spdlog REQUIRED)
find_package(Boost 1.74 REQUIRED)  # Beast and Asio (speechmesh web): header-only
# What links Boost.Beast links this. GCC 12 reports a false maybe-uninitialized inside Beast's HTTP parser
# (a boost::optional in basic_parser::do_field, inlined under -fsanitize=address), and under
# -fsanitize=thread that Asio's std::atomic_thread_fence is not supported (-Wtsan); -Werror would fail both.
add_library(speechmesh_beast INTERFACE)
target_link_libraries(speechmesh_beast INTERFACE Boost::headers)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(speechmesh_beast INTERFACE -Wno-maybe-uninitialized -Wno-tsan)
endif()

# Where the installed default configuration (phoneme inventory, symbol maps) lives; programs also look
# next to the source tree so that a build directory works without installing.
set(SPEECHMESH_CONFIG_DIR "${CMAKE_CURRENT_SOURCE_DIR}/config")

# The rooms, each a static library (CONTRIBUTING.md says what may include what), bottom up.
add_subdirectory(core)
add_subdirectory(protocol)
add_subdirectory(platform)
add_subdirectory(voices)
add_subdirectory(recognizers)
add_subdirectory(exporters)
add_subdirectory(importers)
add_subdirectory(demo)
add_subdirectory(clients)
add_subdirectory(daemon)
add_subdirectory(proxy)
add_subdirectory(tools)

if(SPEECHMESH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SPEECHMESH_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
