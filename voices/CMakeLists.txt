# Text-to-speech engines with their phoneme timing: espeak-ng and flite, behind one voice name (tts.h).
add_library(speechmesh_voices STATIC espeak_tts.cc flite_tts.cc tts.cc)
target_link_libraries(speechmesh_voices PUBLIC speechmesh_speech PRIVATE PkgConfig::ESPEAK ${SPEECHMESH_FLITE_LIBS} m)
target_include_directories(speechmesh_voices PRIVATE ${SPEECHMESH_FLITE_INCLUDE})
