# Writers of results: face-parameter tracks as CSV, .npy, glTF (.glb) or OBJ frames; feature matrices as CSV;
# ARKit weights as Live Link Face's CSV.
add_library(speechmesh_exporters STATIC avatar.cc csv.cc gltf.cc gltf_buffers.cc labels.cc livelink.cc tracks.cc)
target_link_libraries(speechmesh_exporters PUBLIC speechmesh_model PRIVATE TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json)
