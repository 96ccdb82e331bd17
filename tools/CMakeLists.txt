add_library(speechmesh_tts STATIC tts/espeak_tts.cc)
target_include_directories(speechmesh_tts PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(speechmesh_tts PUBLIC speechmesh_core PRIVATE PkgConfig::ESPEAK)

add_library(speechmesh_cli STATIC
  cli/config_paths.cc
  cli/csv.cc
  cli/features_command.cc
  cli/demo_command.cc
  cli/corpus_synth.cc
  cli/corpus_command.cc
  cli/biwi_import.cc
  cli/model_command.cc
  cli/eval_command.cc
  cli/gltf_export.cc
)
target_include_directories(speechmesh_cli PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(speechmesh_cli PRIVATE SPEECHMESH_SOURCE_CONFIG_DIR="${SPEECHMESH_CONFIG_DIR}")
target_link_libraries(speechmesh_cli PUBLIC speechmesh_core speechmesh_tts CLI11::CLI11 PRIVATE PkgConfig::LIBARCHIVE TinyGLTF::TinyGLTF)

add_executable(speechmesh speechmesh_main.cc)
target_link_libraries(speechmesh PRIVATE speechmesh_cli speechmesh_clients)
# The programs land at the top of the build tree: build/speechmesh.
set_target_properties(speechmesh PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
