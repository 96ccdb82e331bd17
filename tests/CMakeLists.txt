find_package(GTest REQUIRED)
include(GoogleTest)

# Real data beside the checkout (../shared/data); tests that need it skip with a message when it is absent.
get_filename_component(SPEECHMESH_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)

# speechmesh_test(name source... [SERIAL]): SERIAL tests run alone (RUN_SERIAL).
function(speechmesh_test name)
  cmake_parse_arguments(PARSE_ARGV 1 ARG "SERIAL" "" "")
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE speechmesh_core GTest::gtest GTest::gtest_main
                        PkgConfig::SNDFILE)
  target_compile_definitions(${name} PRIVATE
    SPEECHMESH_SHARED_DATA="${SPEECHMESH_SHARED_DATA}"
    SPEECHMESH_CONFIG_DIR="${SPEECHMESH_CONFIG_DIR}"
    SPEECHMESH_BINARY="$<TARGET_FILE:speechmesh>"
    SPEECHMESH_BINARY_DIR="${PROJECT_BINARY_DIR}"
    SPEECHMESH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  # Discovered when CTest runs, so that a build never runs its tests (sanitizer builds among them).
  # (With PRE_TEST the test names are not known at configure time: properties go through here.)
  if(ARG_SERIAL)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 DISCOVERY_MODE PRE_TEST PROPERTIES RUN_SERIAL TRUE)
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 DISCOVERY_MODE PRE_TEST)
  endif()
endfunction()

speechmesh_test(audio_test audio_test.cc)
speechmesh_test(mfcc_test mfcc_test.cc)
speechmesh_test(phonemes_test phonemes_test.cc)
speechmesh_test(labels_test labels_test.cc)
speechmesh_test(spv_test spv_test.cc)
speechmesh_test(features_test features_test.cc)
speechmesh_test(cmvn_test cmvn_test.cc)
speechmesh_test(config_test config_test.cc)
speechmesh_test(layout_test layout_test.cc)
speechmesh_test(cli_test cli_test.cc)
speechmesh_test(mesh_test mesh_test.cc)
speechmesh_test(corpus_test corpus_test.cc)
speechmesh_test(landmark_take_test landmark_take_test.cc)
speechmesh_test(video_import_test video_import_test.cc)
target_link_libraries(video_import_test PRIVATE speechmesh_importers speechmesh_clients speechmesh_demo)
add_dependencies(video_import_test speechmesh speechmeshd)
speechmesh_test(channels_import_test channels_import_test.cc)
target_link_libraries(channels_import_test PRIVATE speechmesh_importers)
add_dependencies(channels_import_test speechmesh)
speechmesh_test(biwi_test biwi_test.cc)
target_link_libraries(biwi_test PRIVATE speechmesh_importers PkgConfig::LIBARCHIVE)
speechmesh_test(demo_corpus_test demo_corpus_test.cc)
target_link_libraries(demo_corpus_test PRIVATE speechmesh_demo)
speechmesh_test(voices_test voices_test.cc)
target_link_libraries(voices_test PRIVATE speechmesh_demo speechmesh_voices)
speechmesh_test(pca_test pca_test.cc)
speechmesh_test(forest_test forest_test.cc)
speechmesh_test(visual_test visual_test.cc)
speechmesh_test(model_test model_test.cc)
target_link_libraries(model_test PRIVATE speechmesh_demo TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json)
speechmesh_test(recognizer_test recognizer_test.cc)
target_link_libraries(recognizer_test PRIVATE speechmesh_recognizers speechmesh_exporters)
speechmesh_test(evaluation_test evaluation_test.cc)
target_link_libraries(evaluation_test PRIVATE speechmesh_demo speechmesh_voices speechmesh_recognizers nlohmann_json::nlohmann_json)
# Counts heap allocations with a replaced operator new: its own binary so no other test is affected.
speechmesh_test(realtime_alloc_test realtime_alloc_test.cc)
target_link_libraries(realtime_alloc_test PRIVATE speechmesh_demo)

# The code is formatted with the repository's .clang-format.
find_program(CLANG_FORMAT clang-format)
if(CLANG_FORMAT)
  file(GLOB_RECURSE SPEECHMESH_SOURCES CONFIGURE_DEPENDS
       ${PROJECT_SOURCE_DIR}/core/*.h ${PROJECT_SOURCE_DIR}/core/*.cc
       ${PROJECT_SOURCE_DIR}/demo/*.h ${PROJECT_SOURCE_DIR}/demo/*.cc
       ${PROJECT_SOURCE_DIR}/exporters/*.h ${PROJECT_SOURCE_DIR}/exporters/*.cc
       ${PROJECT_SOURCE_DIR}/importers/*.h ${PROJECT_SOURCE_DIR}/importers/*.cc
       ${PROJECT_SOURCE_DIR}/platform/*.h ${PROJECT_SOURCE_DIR}/platform/*.cc
       ${PROJECT_SOURCE_DIR}/voices/*.h ${PROJECT_SOURCE_DIR}/voices/*.cc
       ${PROJECT_SOURCE_DIR}/recognizers/*.h ${PROJECT_SOURCE_DIR}/recognizers/*.cc
       ${PROJECT_SOURCE_DIR}/tools/*.h ${PROJECT_SOURCE_DIR}/tools/*.cc
       ${PROJECT_SOURCE_DIR}/tests/*.h ${PROJECT_SOURCE_DIR}/tests/*.cc
       ${PROJECT_SOURCE_DIR}/bench/*.cc)
  add_test(NAME clang_format COMMAND ${CLANG_FORMAT} --dry-run --Werror ${SPEECHMESH_SOURCES})
endif()
speechmesh_test(stream_synth_test stream_synth_test.cc)
target_link_libraries(stream_synth_test PRIVATE speechmesh_demo)
speechmesh_test(protocol_test protocol_test.cc)
target_link_libraries(protocol_test PRIVATE speechmesh_protocol)
speechmesh_test(spsc_ring_test spsc_ring_test.cc)
target_link_libraries(spsc_ring_test PRIVATE speechmesh_daemon)
speechmesh_test(latency_histogram_test latency_histogram_test.cc)
target_link_libraries(latency_histogram_test PRIVATE speechmesh_daemon)
speechmesh_test(daemon_config_test daemon_config_test.cc)
target_link_libraries(daemon_config_test PRIVATE speechmesh_daemon)
speechmesh_test(daemon_test daemon_test.cc)
target_link_libraries(daemon_test PRIVATE speechmesh_clients speechmesh_demo speechmesh_recognizers)
# Three tests run the `speechmesh` program (a c model's training, the Python client, a killed training run):
# it is built with everything, not for these programs alone, so that the threaded tests under
# ThreadSanitizer (scripts/ci.sh) build neither the command line nor the web gateway.
add_dependencies(daemon_test speechmeshd)
# One JACK server at a time, and nothing else loading the machine while devices are timed.
speechmesh_test(audio_device_test audio_device_test.cc SERIAL)
speechmesh_test(capture_test capture_test.cc)
target_link_libraries(capture_test PRIVATE speechmesh_daemon)
add_executable(fake_capture fake_capture.cc)
target_link_libraries(fake_capture PRIVATE speechmesh_daemon)
target_link_libraries(audio_device_test PRIVATE speechmesh_clients speechmesh_demo speechmesh_voices speechmesh_recognizers)
target_compile_definitions(audio_device_test PRIVATE SPEECHMESH_FAKE_CAPTURE="$<TARGET_FILE:fake_capture>")
add_dependencies(audio_device_test speechmeshd fake_capture)
speechmesh_test(web_gateway_test web_gateway_test.cc)
target_link_libraries(web_gateway_test PRIVATE speechmesh_web speechmesh_demo speechmesh_beast
                      nlohmann_json::nlohmann_json)
add_dependencies(web_gateway_test speechmeshd)
if(SPEECHMESH_FUZZ OR SPEECHMESH_FUZZ_REPLAY)
  add_subdirectory(fuzz)
endif()
speechmesh_test(proxy_test proxy_test.cc)
target_link_libraries(proxy_test PRIVATE speechmesh_proxy speechmesh_clients speechmesh_demo)
add_dependencies(proxy_test speechmeshd)  # and `speechmesh`, built with everything (see daemon_test)
speechmesh_test(vmc_test vmc_test.cc)
target_link_libraries(vmc_test PRIVATE speechmesh_vmc speechmesh_demo speechmesh_daemon_config PkgConfig::LIBLO)
add_dependencies(vmc_test speechmeshd)
speechmesh_test(avatar_test avatar_test.cc)
target_link_libraries(avatar_test PRIVATE speechmesh_importers speechmesh_exporters speechmesh_demo TinyGLTF::TinyGLTF)
add_dependencies(avatar_test speechmesh)
speechmesh_test(soak_test soak_test.cc)
target_link_libraries(soak_test PRIVATE speechmesh_clients speechmesh_demo)
add_dependencies(soak_test speechmeshd)
speechmesh_test(fault_test fault_test.cc)
target_link_libraries(fault_test PRIVATE speechmesh_clients speechmesh_demo speechmesh_daemon)
add_dependencies(fault_test speechmeshd)
# The Khronos glTF validator on what `speechmesh synth` and `speechmesh sub` write: it runs under node
# (clients/viewer/node_modules, installed by scripts/install-deps.sh), so the test exists only where node
# does. Release step only in CI (scripts/ci.sh): node is not instrumented.
find_program(NODE_EXECUTABLE node)
if(NODE_EXECUTABLE AND SPEECHMESH_BROWSER_TESTS)
  speechmesh_test(gltf_validator_test gltf_validator_test.cc)
  target_link_libraries(gltf_validator_test PRIVATE speechmesh_clients speechmesh_demo TinyGLTF::TinyGLTF)
  target_compile_definitions(gltf_validator_test PRIVATE SPEECHMESH_NODE="${NODE_EXECUTABLE}")
  add_dependencies(gltf_validator_test speechmeshd speechmesh)
  # The viewer in headless chromium (tests/web/viewer_test.mjs, puppeteer-core); screenshots kept in
  # test-artifacts/web_viewer/. Release step only in CI (scripts/ci.sh), like every browser test.
  speechmesh_test(web_viewer_test web_viewer_test.cc)
  target_link_libraries(web_viewer_test PRIVATE speechmesh_web speechmesh_demo speechmesh_exporters speechmesh_beast
                        nlohmann_json::nlohmann_json)
  target_compile_definitions(web_viewer_test PRIVATE SPEECHMESH_NODE="${NODE_EXECUTABLE}"
                             SPEECHMESH_ARTIFACT_DIR="${PROJECT_BINARY_DIR}/test-artifacts")
  add_dependencies(web_viewer_test speechmeshd speechmesh)
else()
  message(STATUS "node not found or SPEECHMESH_BROWSER_TESTS off: the glTF validator and browser tests "
                 "(Gltf.*, WebViewer.*) are off")
endif()
speechmesh_test(blendshape_test blendshape_test.cc)
target_link_libraries(blendshape_test PRIVATE speechmesh_importers speechmesh_demo)
