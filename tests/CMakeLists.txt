find_package(GTest REQUIRED)
include(GoogleTest)

# Real data beside the checkout (../shared/data); tests that need it skip with a message when it is absent.
get_filename_component(SPEECHMESH_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)

# The tests' helpers (tests/support/): headers over the libraries, which benches may use too.
add_library(speechmesh_test_support INTERFACE)
target_include_directories(speechmesh_test_support INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(speechmesh_test_support INTERFACE speechmesh_clients)

# Every test carries labels; scripts/ci.sh chooses each step's tests by them (-L, -LE):
#   unit      in one process, no daemon, no program run
#   daemon    starts a daemon (a speechmeshd process or an in-process one) and talks to it over sockets
#   cli       runs the `speechmesh` program (not built for the ThreadSanitizer step)
#   threaded  its threads are what it tests: run under ThreadSanitizer too
#   device    audio devices (JACK's dummy driver, the fake capture helper): the release step only
#   browser   runs node or headless chromium: the release step only
#   decoder   decodes many recordings or videos inside PocketSphinx, FFmpeg or dlib, which no sanitizer
#             instruments: the release step only
#   timing    judges wall-clock latency, which a sanitizer's slowdown only blurs: the release step only
#   fuzz      replays a fuzz target's corpus
#   format    the clang-format check
set(SPEECHMESH_TEST_LABELS unit daemon cli threaded device browser decoder timing fuzz format)

function(speechmesh_check_labels what)
  if(NOT ARGN)
    message(FATAL_ERROR "test ${what}: no LABELS (tests/CMakeLists.txt lists them)")
  endif()
  foreach(l ${ARGN})
    if(NOT l IN_LIST SPEECHMESH_TEST_LABELS)
      message(FATAL_ERROR "test ${what}: unknown label '${l}' (known: ${SPEECHMESH_TEST_LABELS})")
    endif()
  endforeach()
endfunction()

# The tests of program `name` that gtest `filter` matches, discovered when CTest runs, with `labels`. The
# labels are set by a file of ours that CTest reads after the discovery's: gtest_discover_tests passes a
# property's list value on as separate words in this mode. `k` numbers a program's discoveries.
function(speechmesh_discover name k filter labels serial)
  speechmesh_check_labels("${name} (${filter})" ${labels})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 DISCOVERY_MODE PRE_TEST TEST_FILTER "${filter}"
                       TEST_LIST ${name}_${k}_TESTS PROPERTIES ${serial})
  set(file "${CMAKE_CURRENT_BINARY_DIR}/${name}_${k}_labels.cmake")
  file(WRITE "${file}" "if(${name}_${k}_TESTS)\n  set_tests_properties(\${${name}_${k}_TESTS} PROPERTIES LABELS \"${labels}\")\nendif()\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES "${file}")
endfunction()

# speechmesh_test(name source... LABELS label... [SERIAL] [PART filter=label,label ...])
# One GoogleTest program; its tests carry LABELS. A PART gives the tests that match a gtest filter other
# labels instead (the rest keep LABELS). SERIAL tests run alone (RUN_SERIAL).
function(speechmesh_test name)
  cmake_parse_arguments(PARSE_ARGV 1 ARG "SERIAL" "" "LABELS;PART")
  speechmesh_check_labels(${name} ${ARG_LABELS})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE speechmesh_core speechmesh_test_support GTest::gtest GTest::gtest_main
                        PkgConfig::SNDFILE)
  target_compile_definitions(${name} PRIVATE
    SPEECHMESH_SHARED_DATA="${SPEECHMESH_SHARED_DATA}"
    SPEECHMESH_CONFIG_DIR="${SPEECHMESH_CONFIG_DIR}"
    SPEECHMESH_BINARY="$<TARGET_FILE:speechmesh>"
    SPEECHMESH_BINARY_DIR="${PROJECT_BINARY_DIR}"
    SPEECHMESH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  set(serial)
  if(ARG_SERIAL)
    set(serial RUN_SERIAL TRUE)
  endif()
  # Discovered when CTest runs, so that a build never runs its tests (sanitizer builds among them).
  set(k 0)
  set(rest "")
  foreach(part ${ARG_PART})
    string(FIND "${part}" "=" eq)
    string(SUBSTRING "${part}" 0 ${eq} filter)
    math(EXPR from "${eq} + 1")
    string(SUBSTRING "${part}" ${from} -1 labels)
    string(REPLACE "," ";" labels "${labels}")
    speechmesh_discover(${name} ${k} "${filter}" "${labels}" "${serial}")
    math(EXPR k "${k} + 1")
    string(APPEND rest ":${filter}")
  endforeach()
  if(rest)
    string(SUBSTRING "${rest}" 1 -1 rest)
    set(rest "-${rest}")  # gtest: everything but the parts
  else()
    set(rest "*")
  endif()
  speechmesh_discover(${name} ${k} "${rest}" "${ARG_LABELS}" "${serial}")
  foreach(l ${ARG_LABELS})
    set_property(GLOBAL APPEND PROPERTY SPEECHMESH_TESTS_${l} ${name})
  endforeach()
endfunction()

# ---- unit tests, by the room they test (tests/unit/<room>/)

speechmesh_test(audio_test unit/speech/audio_test.cc LABELS unit)
speechmesh_test(mfcc_test unit/speech/mfcc_test.cc LABELS unit)
speechmesh_test(phonemes_test unit/speech/phonemes_test.cc LABELS unit)
speechmesh_test(labels_test unit/speech/labels_test.cc LABELS unit)
speechmesh_test(spv_test unit/speech/spv_test.cc LABELS unit)
speechmesh_test(features_test unit/speech/features_test.cc LABELS unit)
speechmesh_test(cmvn_test unit/speech/cmvn_test.cc LABELS unit)
speechmesh_test(config_test unit/speech/config_test.cc LABELS unit)

speechmesh_test(mesh_test unit/face/mesh_test.cc LABELS unit)
speechmesh_test(corpus_test unit/face/corpus_test.cc LABELS unit)
speechmesh_test(landmark_take_test unit/face/landmark_take_test.cc LABELS unit)
speechmesh_test(pca_test unit/face/pca_test.cc LABELS unit)
speechmesh_test(visual_test unit/face/visual_test.cc LABELS unit)

# The forest trains on a thread pool: ThreadSanitizer watches it.
speechmesh_test(forest_test unit/model/forest_test.cc LABELS unit threaded)
speechmesh_test(model_test unit/model/model_test.cc LABELS unit)
target_link_libraries(model_test PRIVATE speechmesh_demo TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json)
speechmesh_test(stream_synth_test unit/model/stream_synth_test.cc LABELS unit)
target_link_libraries(stream_synth_test PRIVATE speechmesh_demo)
# Counts heap allocations with a replaced operator new: its own binary so no other test is affected.
speechmesh_test(realtime_alloc_test unit/model/realtime_alloc_test.cc LABELS unit threaded)
target_link_libraries(realtime_alloc_test PRIVATE speechmesh_demo)

speechmesh_test(evaluation_test unit/eval/evaluation_test.cc LABELS unit)
target_link_libraries(evaluation_test PRIVATE speechmesh_demo speechmesh_voices speechmesh_recognizers
                      nlohmann_json::nlohmann_json)

speechmesh_test(protocol_test unit/protocol/protocol_test.cc LABELS unit)
target_link_libraries(protocol_test PRIVATE speechmesh_protocol)

speechmesh_test(spsc_ring_test unit/platform/spsc_ring_test.cc LABELS unit threaded)
target_link_libraries(spsc_ring_test PRIVATE speechmesh_platform)

speechmesh_test(latency_histogram_test unit/daemon/latency_histogram_test.cc LABELS unit)
target_link_libraries(latency_histogram_test PRIVATE speechmesh_daemon)
speechmesh_test(admission_test unit/daemon/admission_test.cc LABELS unit)
target_link_libraries(admission_test PRIVATE speechmesh_daemon)
speechmesh_test(daemon_config_test unit/daemon/daemon_config_test.cc LABELS unit)
target_link_libraries(daemon_config_test PRIVATE speechmesh_daemon)
speechmesh_test(capture_test unit/daemon/capture_test.cc LABELS unit threaded)
target_link_libraries(capture_test PRIVATE speechmesh_daemon)

# The recogniser's accuracy, chunking and restart tests decode many recordings inside PocketSphinx; its
# other tests (Reset, one long utterance, errors) run its wrapper under every sanitizer.
speechmesh_test(recognizer_test unit/recognizers/recognizer_test.cc LABELS unit
  PART "Recognizer.PhonesMatch*:Recognizer.SegmentsDoNotDepend*:Recognizer.UtteranceRestarts*=unit,decoder")
target_link_libraries(recognizer_test PRIVATE speechmesh_recognizers speechmesh_exporters)
# The recognised-stream path offline: PocketSphinx decodes a sentence per test.
speechmesh_test(live_synthesis_test unit/recognizers/live_synthesis_test.cc LABELS unit decoder)
target_link_libraries(live_synthesis_test PRIVATE speechmesh_recognizers speechmesh_demo)

speechmesh_test(voices_test unit/voices/voices_test.cc LABELS unit)
target_link_libraries(voices_test PRIVATE speechmesh_demo speechmesh_voices)

speechmesh_test(biwi_test unit/importers/biwi_test.cc LABELS unit)
target_link_libraries(biwi_test PRIVATE speechmesh_importers PkgConfig::LIBARCHIVE)
speechmesh_test(blendshape_test unit/importers/blendshape_test.cc LABELS unit)
target_link_libraries(blendshape_test PRIVATE speechmesh_importers speechmesh_demo)

speechmesh_test(demo_corpus_test unit/demo/demo_corpus_test.cc LABELS unit)
target_link_libraries(demo_corpus_test PRIVATE speechmesh_demo)

# ---- system tests (tests/system/): daemons, the command line, devices, browsers

# The include table (CONTRIBUTING.md) on every file of the tree.
speechmesh_test(layout_test system/layout_test.cc LABELS unit)

speechmesh_test(cli_test system/cli_test.cc LABELS cli
  PART "Cli.RecognizeWrites*=cli,decoder")
add_dependencies(cli_test speechmesh)

# A c model's training, the Python client and a killed training run run the `speechmesh` program: it is
# built with everything, so the threaded tests under ThreadSanitizer (scripts/ci.sh) build neither the
# command line nor the web gateway, and leave those to the release and AddressSanitizer steps.
speechmesh_test(daemon_test system/daemon_test.cc LABELS daemon threaded
  PART "Daemon.RecordedStreamLatency*=daemon,timing"
  PART "Daemon.AMissingRecogniserModel*:Daemon.ThePythonClient*=daemon,cli")
target_link_libraries(daemon_test PRIVATE speechmesh_clients speechmesh_demo speechmesh_recognizers)
add_dependencies(daemon_test speechmeshd)

# Admission by measured load: each daemon serves a dozen streams at real time for about 14 s, and the
# decisions follow what this machine can do beside them: alone, in the release step.
speechmesh_test(daemon_admission_test system/admission_test.cc LABELS daemon timing SERIAL)
target_link_libraries(daemon_admission_test PRIVATE speechmesh_clients speechmesh_demo)
add_dependencies(daemon_admission_test speechmeshd)

speechmesh_test(fault_test system/fault_test.cc LABELS daemon threaded
  PART "Fault.AKilledOrStarvedTraining*=daemon,cli")
target_link_libraries(fault_test PRIVATE speechmesh_clients speechmesh_demo speechmesh_daemon)
add_dependencies(fault_test speechmeshd)

speechmesh_test(soak_test system/soak_test.cc LABELS daemon threaded)
target_link_libraries(soak_test PRIVATE speechmesh_clients speechmesh_demo)
add_dependencies(soak_test speechmeshd)

speechmesh_test(proxy_test system/proxy_test.cc LABELS daemon threaded
  PART "Proxy.TheCommand*=daemon,cli")
target_link_libraries(proxy_test PRIVATE speechmesh_proxy speechmesh_clients speechmesh_demo)
add_dependencies(proxy_test speechmeshd)

# One JACK server at a time, and nothing else loading the machine while devices are timed.
add_executable(fake_capture support/fake_capture.cc)
target_link_libraries(fake_capture PRIVATE speechmesh_daemon)
speechmesh_test(audio_device_test system/audio_device_test.cc LABELS daemon device SERIAL)
# libjack: an in-process JACK client times the voice where it leaves the daemon's output port.
pkg_check_modules(JACK REQUIRED IMPORTED_TARGET jack)
target_link_libraries(audio_device_test PRIVATE speechmesh_clients speechmesh_demo speechmesh_voices
                      speechmesh_recognizers PkgConfig::JACK)
target_compile_definitions(audio_device_test PRIVATE SPEECHMESH_FAKE_CAPTURE="$<TARGET_FILE:fake_capture>")
add_dependencies(audio_device_test speechmeshd fake_capture)

# The web gateway hands work between threads through Boost.Asio, whose std::atomic_thread_fence GCC's
# ThreadSanitizer does not support (-Wtsan): not `threaded`; AddressSanitizer runs it.
speechmesh_test(web_gateway_test system/web_gateway_test.cc LABELS daemon)
target_link_libraries(web_gateway_test PRIVATE speechmesh_web speechmesh_demo speechmesh_beast
                      nlohmann_json::nlohmann_json)
add_dependencies(web_gateway_test speechmeshd)

speechmesh_test(vmc_test system/vmc_test.cc LABELS daemon)
target_link_libraries(vmc_test PRIVATE speechmesh_vmc speechmesh_demo speechmesh_daemon_config PkgConfig::LIBLO)
add_dependencies(vmc_test speechmeshd)

speechmesh_test(avatar_test system/avatar_test.cc LABELS cli)
target_link_libraries(avatar_test PRIVATE speechmesh_importers speechmesh_exporters speechmesh_demo
                      TinyGLTF::TinyGLTF)
add_dependencies(avatar_test speechmesh)

speechmesh_test(channels_import_test system/channels_import_test.cc LABELS cli)
target_link_libraries(channels_import_test PRIVATE speechmesh_importers)
add_dependencies(channels_import_test speechmesh)

# Tracking real video decodes and tracks every frame inside FFmpeg and dlib; the decoder's error paths
# (VideoDecoder.*) run under AddressSanitizer too.
speechmesh_test(video_import_test system/video_import_test.cc LABELS cli daemon decoder
  PART "VideoDecoder.*=unit")
target_link_libraries(video_import_test PRIVATE speechmesh_importers speechmesh_clients speechmesh_demo)
add_dependencies(video_import_test speechmesh speechmeshd)

# The Khronos glTF validator on what `speechmesh synth` and `speechmesh sub` write: it runs under node
# (clients/viewer/node_modules, installed by scripts/install-deps.sh), so the test exists only where node
# does.
find_program(NODE_EXECUTABLE node)
if(NODE_EXECUTABLE AND SPEECHMESH_BROWSER_TESTS)
  speechmesh_test(gltf_validator_test system/gltf_validator_test.cc LABELS browser cli daemon)
  target_link_libraries(gltf_validator_test PRIVATE speechmesh_clients speechmesh_demo TinyGLTF::TinyGLTF)
  target_compile_definitions(gltf_validator_test PRIVATE SPEECHMESH_NODE="${NODE_EXECUTABLE}")
  add_dependencies(gltf_validator_test speechmeshd speechmesh)
  # The viewer in headless chromium (tests/web/viewer_test.mjs, puppeteer-core); screenshots kept in
  # test-artifacts/web_viewer/.
  speechmesh_test(web_viewer_test system/web_viewer_test.cc LABELS browser daemon)
  target_link_libraries(web_viewer_test PRIVATE speechmesh_web speechmesh_demo speechmesh_exporters
                        speechmesh_beast nlohmann_json::nlohmann_json)
  target_compile_definitions(web_viewer_test PRIVATE SPEECHMESH_NODE="${NODE_EXECUTABLE}"
                             SPEECHMESH_ARTIFACT_DIR="${PROJECT_BINARY_DIR}/test-artifacts")
  add_dependencies(web_viewer_test speechmeshd speechmesh)
else()
  message(STATUS "node not found or SPEECHMESH_BROWSER_TESTS off: the glTF validator and browser tests "
                 "(Gltf.*, WebViewer.*) are off")
endif()

# The code is formatted with the repository's .clang-format: every source of every room the layout test
# knows (tests/rooms.txt, which it reads too).
find_program(CLANG_FORMAT clang-format)
if(CLANG_FORMAT)
  file(STRINGS ${CMAKE_CURRENT_SOURCE_DIR}/rooms.txt rooms REGEX "^[a-z]")
  set(globs)
  foreach(line ${rooms})
    string(REGEX MATCH "^[^ ]+" room "${line}")
    list(APPEND globs ${PROJECT_SOURCE_DIR}/${room}/*.h ${PROJECT_SOURCE_DIR}/${room}/*.cc)
  endforeach()
  file(GLOB_RECURSE SPEECHMESH_SOURCES CONFIGURE_DEPENDS ${globs})
  list(FILTER SPEECHMESH_SOURCES EXCLUDE REGEX "/node_modules/")
  add_test(NAME clang_format COMMAND ${CLANG_FORMAT} --dry-run --Werror ${SPEECHMESH_SOURCES})
  set_tests_properties(clang_format PROPERTIES LABELS format)
endif()

# The programs of the tests that carry a label, as one target to build (scripts/ci.sh builds
# tests_threaded for the ThreadSanitizer step).
foreach(l ${SPEECHMESH_TEST_LABELS})
  get_property(programs GLOBAL PROPERTY SPEECHMESH_TESTS_${l})
  if(programs)
    add_custom_target(tests_${l})
    add_dependencies(tests_${l} ${programs})
  endif()
endforeach()

# A test without labels fails the configure: the GoogleTest programs check theirs in speechmesh_test, and
# each directory that adds tests has this run once it has added them all (cmake_language(DEFER)).
function(speechmesh_check_directory_labels)
  get_property(tests DIRECTORY PROPERTY TESTS)
  foreach(t ${tests})
    get_test_property(${t} LABELS labels)
    if(NOT labels)
      message(FATAL_ERROR "test ${t} (${CMAKE_CURRENT_SOURCE_DIR}) has no LABELS")
    endif()
    speechmesh_check_labels(${t} ${labels})
  endforeach()
endfunction()
cmake_language(DEFER CALL speechmesh_check_directory_labels)

if(SPEECHMESH_FUZZ OR SPEECHMESH_FUZZ_REPLAY)
  add_subdirectory(fuzz)
endif()
