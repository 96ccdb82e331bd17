add_library(speechmesh_core STATIC
  articulation.cc
  atomic_file.cc
  corpus.cc
  demo_signal.cc
  evaluation.cc
  face_rig.cc
  audio.cc
  face_model.cc
  stream_synth.cc
  feature_config.cc
  features.cc
  label_stream.cc
  labels.cc
  mesh.cc
  mfcc.cc
  model_io.cc
  pca.cc
  text.cc
  phonemes.cc
  regressor.cc
  sha256.cc
  visual.cc
)
target_include_directories(speechmesh_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(speechmesh_core
  PUBLIC Eigen3::Eigen
  PRIVATE PkgConfig::SNDFILE PkgConfig::SAMPLERATE PkgConfig::KISSFFT tomlplusplus::tomlplusplus
          nlohmann_json::nlohmann_json OpenSSL::Crypto)
# msgpack-cxx is header-only; without Boost.
target_compile_definitions(speechmesh_core PUBLIC MSGPACK_NO_BOOST MSGPACK_DEFAULT_API_VERSION=3)
