# The evaluation: held-out tests, error metrics and the paper's comparisons; judged on real faces
# (real_faces.cc: landmark corpora against the lips tracked in their video).
add_library(speechmesh_eval STATIC evaluation.cc eval_report.cc phone_metrics.cc real_faces.cc)
target_link_libraries(speechmesh_eval PUBLIC speechmesh_model PRIVATE nlohmann_json::nlohmann_json)
