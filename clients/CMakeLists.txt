add_library(speechmesh_clients STATIC clients.cc web_gateway.cc)
target_include_directories(speechmesh_clients PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(speechmesh_clients PUBLIC speechmesh_protocol cppzmq PkgConfig::ZMQ
                      PRIVATE speechmesh_speech speechmesh_platform speechmesh_beast nlohmann_json::nlohmann_json
                              pthread)
# Where `speechmesh web` finds the viewer page and the npm packages scripts/install-deps.sh installs there.
target_compile_definitions(speechmesh_clients PRIVATE SPEECHMESH_VIEWER_DIR="${PROJECT_SOURCE_DIR}/clients/viewer")
