# What the programs take from the machine they run on: where the default configuration files are
# ($SPEECHMESH_CONFIG_DIR, the source tree, the installed share/), a thread pool, a monotonic clock,
# percentiles, and the generic real-time pieces (a lock-free ring, a futex wake word, the outboxes).
add_library(speechmesh_platform STATIC config_paths.cc outbox.cc)
target_compile_definitions(speechmesh_platform PRIVATE SPEECHMESH_SOURCE_CONFIG_DIR="${SPEECHMESH_CONFIG_DIR}")
target_link_libraries(speechmesh_platform PUBLIC speechmesh_speech)
