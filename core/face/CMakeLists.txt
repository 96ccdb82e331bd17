# The face: meshes, corpora, PCA, visual preparation and post-processing (spline, bilabial constraint,
# silence, low-pass).
add_library(speechmesh_face STATIC corpus.cc corpus_manifest.cc corpus_writer.cc landmark_take.cc mesh.cc
                                   mouth_channels.cc normals.cc pca.cc visual.cc)
target_link_libraries(speechmesh_face PUBLIC speechmesh_speech)
