# Phone recognition from audio alone, as a stream (phone_recognizer.h): PocketSphinx's phone loop first;
# and the daemon's recognised-stream path offline (live_synthesis.h).
add_library(speechmesh_recognizers STATIC live_synthesis.cc phone_recognizer.cc pocketsphinx_recognizer.cc)
target_link_libraries(speechmesh_recognizers PUBLIC speechmesh_model
                      PRIVATE ${SPEECHMESH_LIB_pocketsphinx} ${SPEECHMESH_LIB_sphinxbase} m)
target_include_directories(speechmesh_recognizers PRIVATE ${SPEECHMESH_POCKETSPHINX_INCLUDE}
                           ${SPEECHMESH_SPHINXBASE_INCLUDE} ${SPEECHMESH_SPHINXBASE_INCLUDE}/..)
