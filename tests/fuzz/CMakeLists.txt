# Fuzz targets for every decoder and reader speechmesh owns. With SPEECHMESH_FUZZ=ON (clang, built with
# -fsanitize=fuzzer-no-link,address,undefined; see scripts/fuzz.sh) each is a libFuzzer binary;
# otherwise each links a small replay driver. Either way CTest replays the seed corpus and the
# regressions (inputs that once failed) of every target.
cmake_language(DEFER CALL speechmesh_check_directory_labels)
set(SPEECHMESH_FUZZ_TARGETS protocol model config labels mesh audio web)
foreach(t ${SPEECHMESH_FUZZ_TARGETS})
  if(SPEECHMESH_FUZZ)
    add_executable(fuzz_${t} fuzz_${t}.cc)
    target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
    set(replay_args -runs=0)
  else()
    add_executable(fuzz_${t} fuzz_${t}.cc replay_main.cc)
    set(replay_args)
  endif()
  # Each links the one library it reads with (scripts/fuzz.sh builds only these, under clang's sanitizers).
  if(t STREQUAL "protocol")
    target_link_libraries(fuzz_${t} PRIVATE speechmesh_protocol)
  elseif(t STREQUAL "config")
    target_link_libraries(fuzz_${t} PRIVATE speechmesh_speech speechmesh_daemon_config)
  elseif(t STREQUAL "mesh")
    target_link_libraries(fuzz_${t} PRIVATE speechmesh_face)
  elseif(t STREQUAL "model")
    target_link_libraries(fuzz_${t} PRIVATE speechmesh_model)
  elseif(t STREQUAL "web")  # the gateway's routing and Boost.Beast's HTTP parser
    target_link_libraries(fuzz_${t} PRIVATE speechmesh_web speechmesh_beast)
  else()  # audio, labels
    target_link_libraries(fuzz_${t} PRIVATE speechmesh_speech)
  endif()
  target_compile_definitions(fuzz_${t} PRIVATE SPEECHMESH_CONFIG_DIR="${SPEECHMESH_CONFIG_DIR}")
  add_test(NAME fuzz_replay_${t}
           COMMAND fuzz_${t} ${replay_args} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t}
                   ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${t})
  set_tests_properties(fuzz_replay_${t} PROPERTIES LABELS fuzz)
endforeach()

if(NOT SPEECHMESH_FUZZ)
  add_executable(fuzz_make_seeds make_seeds.cc)
  target_link_libraries(fuzz_make_seeds PRIVATE speechmesh_core speechmesh_protocol speechmesh_daemon_config)
  target_compile_definitions(fuzz_make_seeds PRIVATE SPEECHMESH_CONFIG_DIR="${SPEECHMESH_CONFIG_DIR}")
endif()
