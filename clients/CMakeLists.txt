add_library(speechmesh_clients STATIC clients.cc)
target_include_directories(speechmesh_clients PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(speechmesh_clients PUBLIC speechmesh_protocol cppzmq PkgConfig::ZMQ
                      PRIVATE speechmesh_speech speechmesh_platform)
