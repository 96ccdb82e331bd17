add_library(speechmesh_daemon STATIC
  capture.cc
  child_process.cc
  config.cc
  daemon.cc
  engine.cc
  ingest.cc
  log.cc
  playback.cc
  recognition.cc
  sources.cc
  stream.cc
)
target_include_directories(speechmesh_daemon PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(speechmesh_daemon PUBLIC SPEECHMESH_VERSION="${PROJECT_VERSION}")
target_link_libraries(speechmesh_daemon PUBLIC speechmesh_model speechmesh_protocol cppzmq PkgConfig::ZMQ
                      spdlog::spdlog speechmesh_recognizers PRIVATE speechmesh_voices speechmesh_platform PkgConfig::PORTAUDIO)

add_executable(speechmeshd speechmeshd_main.cc)
target_link_libraries(speechmeshd PRIVATE speechmesh_daemon CLI11::CLI11)
set_target_properties(speechmeshd PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
