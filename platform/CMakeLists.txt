# What the programs take from the machine they run on: where the default configuration files are
# ($SPEECHMESH_CONFIG_DIR, the source tree, the installed share/), and a thread pool.
add_library(speechmesh_platform STATIC config_paths.cc)
target_compile_definitions(speechmesh_platform PRIVATE SPEECHMESH_SOURCE_CONFIG_DIR="${SPEECHMESH_CONFIG_DIR}")
target_link_libraries(speechmesh_platform PUBLIC speechmesh_speech)
