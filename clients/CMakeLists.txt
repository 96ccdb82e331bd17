add_library(speechmesh_clients STATIC clients.cc commands.cc)
target_include_directories(speechmesh_clients PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(speechmesh_clients PUBLIC speechmesh_protocol speechmesh_cli cppzmq PkgConfig::ZMQ)
