# The speech front end: audio input, MFCC, the phoneme inventory, label readers, the label stream (S, P),
# the feature configuration and the feature stream X = [C, S].
add_library(speechmesh_speech STATIC audio.cc cmvn.cc feature_config.cc features.cc label_stream.cc labels.cc mfcc.cc
                                     phonemes.cc)
target_link_libraries(speechmesh_speech PUBLIC speechmesh_base
                      PRIVATE PkgConfig::SNDFILE PkgConfig::SAMPLERATE PkgConfig::KISSFFT
                              nlohmann_json::nlohmann_json)
