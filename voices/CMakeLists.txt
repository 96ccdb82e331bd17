# Text-to-speech engines with their phoneme timing: espeak-ng.
add_library(speechmesh_voices STATIC espeak_tts.cc)
target_link_libraries(speechmesh_voices PUBLIC speechmesh_speech PRIVATE PkgConfig::ESPEAK)
