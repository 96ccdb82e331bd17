# The configuration schema alone (the config fuzz target and the seed maker need no more of the daemon).
add_library(speechmesh_daemon_config STATIC config.cc)
target_include_directories(speechmesh_daemon_config PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(speechmesh_daemon_config PUBLIC speechmesh_base speechmesh_recognizers)

add_library(speechmesh_daemon STATIC
  capture.cc
  child_process.cc
  control_router.cc
  daemon.cc
  engine.cc
  ingest.cc
  log.cc
  outbox.cc
  playback.cc
  recognition.cc
  sources.cc
  stream.cc
  vmc_output.cc
)
target_include_directories(speechmesh_daemon PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(speechmesh_daemon PUBLIC SPEECHMESH_VERSION="${PROJECT_VERSION}")
target_link_libraries(speechmesh_daemon PUBLIC speechmesh_daemon_config speechmesh_model speechmesh_protocol cppzmq PkgConfig::ZMQ
                      spdlog::spdlog speechmesh_recognizers PRIVATE speechmesh_voices speechmesh_platform PkgConfig::PORTAUDIO
                      speechmesh_vmc)

# `speechmesh proxy` (proxy.h): one endpoint in front of several daemons; it uses the clients' CURVE setup.
add_library(speechmesh_proxy STATIC proxy.cc)
target_link_libraries(speechmesh_proxy PUBLIC speechmesh_daemon speechmesh_clients)

add_executable(speechmeshd speechmeshd_main.cc)
target_link_libraries(speechmeshd PRIVATE speechmesh_daemon CLI11::CLI11)
set_target_properties(speechmeshd PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
