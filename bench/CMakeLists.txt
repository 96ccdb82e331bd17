add_executable(features_bench features_bench.cc)
target_link_libraries(features_bench PRIVATE speechmesh_core benchmark::benchmark)
target_compile_definitions(features_bench PRIVATE SPEECHMESH_CONFIG_DIR="${SPEECHMESH_CONFIG_DIR}")
set_target_properties(features_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
