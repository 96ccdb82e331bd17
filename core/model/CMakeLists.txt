# The model: the regressors (random forest, ridge), the trained face model (training and synthesis), its
# file format and the streaming synthesizer.
add_library(speechmesh_model STATIC face_model.cc forest_bins.cc model_io.cc packed_forest.cc regressor.cc
                                    ridge.cc stream_synth.cc)
target_link_libraries(speechmesh_model PUBLIC speechmesh_face)
