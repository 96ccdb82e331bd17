# The algorithms, one static library per room, each linking only the rooms below it:
#   base -> speech -> face -> model -> eval
# (no threads, no sockets, no globals; no I/O beyond the files and buffers a function is handed).
add_subdirectory(base)
add_subdirectory(speech)
add_subdirectory(face)
add_subdirectory(model)
add_subdirectory(eval)

# The whole core in one name, for the tests and benchmarks that exercise the pipeline end to end.
add_library(speechmesh_core INTERFACE)
target_link_libraries(speechmesh_core INTERFACE speechmesh_eval)
