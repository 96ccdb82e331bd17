# The `speechmesh` command line: its subcommands (cli/) and its main.
add_library(speechmesh_cli STATIC
  cli/client_commands.cc
  cli/corpus_command.cc
  cli/demo_command.cc
  cli/eval_command.cc
  cli/features_command.cc
  cli/model_command.cc
  cli/recognize_command.cc
)
target_include_directories(speechmesh_cli PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(speechmesh_cli
  PUBLIC CLI11::CLI11 speechmesh_speech
  PRIVATE nlohmann_json::nlohmann_json
  PRIVATE speechmesh_eval speechmesh_demo speechmesh_exporters speechmesh_importers speechmesh_platform
          speechmesh_clients speechmesh_web speechmesh_vmc speechmesh_proxy speechmesh_recognizers)

add_executable(speechmesh speechmesh_main.cc)
target_link_libraries(speechmesh PRIVATE speechmesh_cli)
# The programs land at the top of the build tree: build/speechmesh.
set_target_properties(speechmesh PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
