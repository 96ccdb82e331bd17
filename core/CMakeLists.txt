add_library(speechmesh_core STATIC
  articulation.cc
  atomic_file.cc
  corpus.cc
  demo_signal.cc
  face_rig.cc
  audio.cc
  feature_config.cc
  features.cc
  label_stream.cc
  labels.cc
  mesh.cc
  mfcc.cc
  phonemes.cc
)
target_include_directories(speechmesh_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(speechmesh_core
  PUBLIC Eigen3::Eigen
  PRIVATE PkgConfig::SNDFILE PkgConfig::SAMPLERATE PkgConfig::KISSFFT tomlplusplus::tomlplusplus
          nlohmann_json::nlohmann_json)
