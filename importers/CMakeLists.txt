# Readers of other corpora's layouts into a speechmesh corpus: the Biwi 3D Audiovisual Corpus; Live Link
# Face's take CSV (blendshape weights).
add_library(speechmesh_importers STATIC biwi.cc livelink.cc take.cc)
target_link_libraries(speechmesh_importers PUBLIC speechmesh_face PRIVATE speechmesh_platform PkgConfig::LIBARCHIVE)
