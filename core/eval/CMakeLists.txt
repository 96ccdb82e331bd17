#The evaluation : held - out tests, error metrics and the paper's comparisons.
add_library(speechmesh_eval STATIC evaluation.cc phone_metrics.cc)
    target_link_libraries(speechmesh_eval PUBLIC speechmesh_model PRIVATE nlohmann_json::nlohmann_json)
