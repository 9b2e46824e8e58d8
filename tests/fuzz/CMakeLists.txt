# Fuzz targets (libFuzzer, Debian's clang): a separate build configured with
# clang and -DSONOMAP_FUZZ=ON (make test-fuzz, make fuzz). Each runs for a
# bounded time from its seeds, and replays the inputs kept in regressions/.
# fuzz_all builds every target (make build-fuzz), so a new one needs no list
# elsewhere.
add_custom_target(fuzz_all)
function(sonomap_fuzz name)
  cmake_parse_arguments(F "" "" "LIBS;SEEDS" ${ARGN})
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${F_LIBS})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  add_dependencies(fuzz_all ${name})
  set(corpus ${CMAKE_CURRENT_BINARY_DIR}/corpus-${name})
  file(MAKE_DIRECTORY ${corpus})
  set(regressions ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  file(MAKE_DIRECTORY ${regressions})
  # New inputs go to the build's corpus; seeds and kept crashes are read only.
  # $SONOMAP_FUZZ_SECONDS (default 30) each: make fuzz sets it longer.
  add_test(NAME fuzz.${name}
           COMMAND sh -c "exec \"$0\" -max_total_time=\${SONOMAP_FUZZ_SECONDS:-30} \"$@\"" $<TARGET_FILE:${name}>
                   -timeout=10 -rss_limit_mb=2048 -print_final_stats=1
                   -artifact_prefix=${CMAKE_CURRENT_BINARY_DIR}/crash-${name}- ${corpus} ${F_SEEDS} ${regressions})
  set_tests_properties(fuzz.${name} PROPERTIES LABELS fuzz TIMEOUT 900)
endfunction()

sonomap_fuzz(fuzz_frame LIBS sonomap_wire SEEDS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/frame)
sonomap_fuzz(fuzz_rest LIBS sonomap_api sonomap_storage sonomap_common SEEDS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/rest)
sonomap_fuzz(fuzz_scenario LIBS sonomap_sim SEEDS ${PROJECT_SOURCE_DIR}/robot_agent/scenarios)
sonomap_fuzz(fuzz_recording LIBS sonomap_agent_io sonomap_sim SEEDS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/recording)
target_compile_definitions(fuzz_recording PRIVATE SONOMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
sonomap_fuzz(fuzz_frames_file LIBS sonomap_agent_io SEEDS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/frames_file)
sonomap_fuzz(fuzz_bag LIBS sonomap_bag SEEDS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/bag)
sonomap_fuzz(fuzz_ros_stream LIBS sonomap_bag SEEDS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/ros_stream)
