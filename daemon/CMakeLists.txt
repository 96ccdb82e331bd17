# The configuration schema alone (the config fuzz target and the seed maker need no more of the daemon).
add_library(speechmesh_daemon_config STATIC config.cc)
target_include_directories(speechmesh_daemon_config PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(speechmesh_daemon_config PUBLIC speechmesh_base speechmesh_recognizers)

add_library(speechmesh_daemon STATIC
  capture.cc
  child_process.cc
  control_router.cc
  daemon.cc
  admission.cc
  engine.cc
  engine_model.cc
  engine_service.cc
  ingest.cc
  log.cc
  playback.cc
  recognition.cc
  sources.cc
  stream.cc
  vmc_output.cc
)
target_include_directories(speechmesh_daemon PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(speechmesh_daemon PUBLIC SPEECHMESH_VERSION="${PROJECT_VERSION}")
target_link_libraries(speechmesh_daemon PUBLIC speechmesh_daemon_config speechmesh_model speechmesh_protocol cppzmq PkgConfig::ZMQ
                      spdlog::spdlog speechmesh_recognizers speechmesh_platform PRIVATE speechmesh_voices PkgConfig::PORTAUDIO
                      speechmesh_vmc)

add_executable(speechmeshd speechmeshd_main.cc)
target_link_libraries(speechmeshd PRIVATE speechmesh_daemon CLI11::CLI11)
set_target_properties(speechmeshd PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
