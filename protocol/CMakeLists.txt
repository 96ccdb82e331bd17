# The wire protocol, one source per message family; wire.h is what they share.
add_library(speechmesh_protocol STATIC wire.cc ingest.cc control.cc publish.cc status.cc viewer.cc)
target_include_directories(speechmesh_protocol PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(speechmesh_protocol PUBLIC speechmesh_base)
