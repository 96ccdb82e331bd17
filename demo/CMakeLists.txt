# The synthetic demo capture: a face rig, coarticulated articulation, a demo signal and the demo corpus
# spoken by espeak-ng. No user's model depends on it.
add_library(speechmesh_demo STATIC arkit_rig.cc articulation.cc corpus_synth.cc demo_signal.cc face_rig.cc)
target_link_libraries(speechmesh_demo PUBLIC speechmesh_face PRIVATE speechmesh_voices speechmesh_platform)
