# Unit tests mirror the source tree; each folder's tests are one binary.
include(GoogleTest)

function(sonomap_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  # Tests include their own helpers from the root ("tests/test_dir.h").
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  gtest_discover_tests(${name}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
    PROPERTIES LABELS "${T_LABELS}" ENVIRONMENT "SONOMAP_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
    DISCOVERY_TIMEOUT 60)
endfunction()

sonomap_test(common_test
  SOURCES unit/common/pose2_test.cpp unit/common/occupancy_grid_test.cpp
          unit/common/map_io_test.cpp unit/common/cli_test.cpp unit/common/json_reader_test.cpp
          unit/common/settings_test.cpp unit/common/sha256_test.cpp unit/common/host_port_test.cpp
  LIBS sonomap_common)
sonomap_test(proto_test
  SOURCES unit/proto/proto_roundtrip_test.cpp unit/wire/frame_file_test.cpp
  LIBS sonomap_wire)

add_subdirectory(unit/sim)
sonomap_test(io_test SOURCES unit/io/recording_test.cpp LIBS sonomap_agent_io sonomap_sim)
# Benchmarks measure the release build; under the sanitizers they would
# measure the sanitizers, so that build skips them.
if(NOT SONOMAP_SANITIZE)
  add_subdirectory(bench)
endif()
sonomap_test(doa_test SOURCES unit/doa/doa_test.cpp LIBS sonomap_doa sonomap_sim)
sonomap_test(frames_test SOURCES unit/frames/frame_builder_test.cpp LIBS sonomap_frames sonomap_sim)
sonomap_test(capture_test SOURCES unit/capture/capture_test.cpp LIBS sonomap_capture sonomap_frames sonomap_sim)
sonomap_test(bag_test SOURCES unit/bag/ros_message_test.cpp LIBS sonomap_bag)
add_subdirectory(integration)
sonomap_test(storage_test SOURCES unit/storage/storage_test.cpp LIBS sonomap_storage)
sonomap_test(mapping_test SOURCES unit/mapping/intensity_engine_test.cpp unit/mapping/sessions_test.cpp
             unit/mapping/raytrace_engine_test.cpp unit/mapping/source_fusion_test.cpp
             unit/mapping/colour_policy_test.cpp LIBS sonomap_mapping)
sonomap_test(ingest_test SOURCES unit/ingest/ingest_test.cpp unit/ingest/map_feed_test.cpp LIBS sonomap_ingest)
add_subdirectory(layout)
sonomap_test(uplink_test SOURCES unit/uplink/spool_test.cpp LIBS sonomap_uplink)
sonomap_test(net_test SOURCES unit/net/net_test.cpp unit/net/viewer_session_test.cpp LIBS sonomap_net)
sonomap_test(live_test SOURCES unit/live/viewer_hub_test.cpp LIBS sonomap_live)
sonomap_test(api_test SOURCES unit/api/rest_test.cpp LIBS sonomap_api Boost::json)
sonomap_test(localization_test SOURCES unit/localization/particle_filter_test.cpp LIBS sonomap_localization)

# The accuracy runner's scoring, and the end-to-end tests of maps over many
# sessions and robots (real servers and agents; tests/accuracy/). Debian's
# python3 (its sqlite3 module). The end-to-end ones run in the release
# build only: under the sanitizers the simulated agents take many minutes.
find_program(SONOMAP_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(SONOMAP_PYTHON3)
  # Every code folder's README names its headers and says what it may include.
  add_test(NAME layout.readmes COMMAND ${SONOMAP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/layout/readmes_test.py ${PROJECT_SOURCE_DIR})
  set_tests_properties(layout.readmes PROPERTIES LABELS "layout")
  # Every route and endpoint by credential, traversal, SQL metacharacters,
  # oversized requests (tests/security/); under the sanitizers too.
  add_test(NAME security.matrix COMMAND ${SONOMAP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/security/security_test.py --build ${PROJECT_BINARY_DIR})
  set_tests_properties(security.matrix PROPERTIES LABELS integration TIMEOUT 600)
  # TLS on loopback with a certificate made for the run (tests/security/tls_test.py).
  add_test(NAME security.tls COMMAND ${SONOMAP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/security/tls_test.py --build ${PROJECT_BINARY_DIR})
  set_tests_properties(security.tls PROPERTIES LABELS integration TIMEOUT 600)
  # The ROS node (ros/sonomap_ros) on a real roscore, launched by its launch
  # file, fed a recording's messages at their rates, streaming to a real
  # server (tests/ros/ros_node_test.py); under the sanitizers too.
  add_test(NAME ros.node COMMAND ${SONOMAP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/ros/ros_node_test.py ${PROJECT_BINARY_DIR}
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(ros.node PROPERTIES LABELS integration TIMEOUT 600)
  add_test(NAME accuracy.scoring COMMAND ${SONOMAP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/accuracy/scoring_test.py)
  if(NOT SONOMAP_SANITIZE)
    add_test(NAME accuracy.sessions
             COMMAND ${SONOMAP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/accuracy/sessions_test.py --build ${PROJECT_BINARY_DIR})
    # The report's fast subsets (one seed, two worlds each) against the bars
    # of the Intensity-maps and Ray-tracing issues.
    add_test(NAME accuracy.intensity_bars
             COMMAND ${SONOMAP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/accuracy/run_accuracy.py --build ${PROJECT_BINARY_DIR}
                     --scenarios corridor-3src,room-1src --methods intensity --seeds 1 --check
                     --out ${PROJECT_BINARY_DIR}/report-quick)
    add_test(NAME accuracy.raytrace_bars
             COMMAND ${SONOMAP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/accuracy/run_accuracy.py --build ${PROJECT_BINARY_DIR}
                     --scenarios room7x4-mixed,corridor-reflective --methods raytrace,raytrace_plain,triangulation
                     --seeds 1 --check --out ${PROJECT_BINARY_DIR}/report-quick-rays)
    # Every engine on 8 worlds drawn at random (seeds drawn and printed):
    # the pipeline must hold on any world; the table goes to the log. (The
    # sweep that measures accuracy is make report's: 40 worlds and 40 pairs.)
    add_test(NAME accuracy.generated
             COMMAND ${SONOMAP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/accuracy/generated.py --build ${PROJECT_BINARY_DIR}
                     --worlds 8 --jobs 1 --out ${PROJECT_BINARY_DIR}/report-generated)
    # About 100-230 s each on an idle 2-core machine; a CI run has taken five
    # to six times that, beside another build. The generated worlds' sessions
    # are of random length: 175-490 s here for 8 of them.
    set_tests_properties(accuracy.sessions accuracy.intensity_bars accuracy.raytrace_bars
                         PROPERTIES LABELS integration TIMEOUT 1500)
    set_tests_properties(accuracy.generated PROPERTIES LABELS integration TIMEOUT 2400)
  endif()
endif()

# The viewer: its own logic with Vitest, and the browser tests (Debian's
# Chromium driven by playwright-core) against a real server fed by real
# agents. Release build only, like the end-to-end tests above.
if(SONOMAP_WEB AND NOT SONOMAP_SANITIZE)
  find_program(SONOMAP_NODE node REQUIRED)
  add_test(NAME web.unit COMMAND ${SONOMAP_NPM} run --silent test WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/web)
  add_test(NAME browser.viewer COMMAND ${SONOMAP_NODE} ${PROJECT_SOURCE_DIR}/tests/browser/viewer_test.mjs --build ${PROJECT_BINARY_DIR})
  add_test(NAME browser.auth COMMAND ${SONOMAP_NODE} ${PROJECT_SOURCE_DIR}/tests/browser/auth_test.mjs --build ${PROJECT_BINARY_DIR})
  add_test(NAME browser.readable COMMAND ${SONOMAP_NODE} ${PROJECT_SOURCE_DIR}/tests/browser/readable_test.mjs --build ${PROJECT_BINARY_DIR})
  set_tests_properties(browser.viewer browser.auth browser.readable PROPERTIES LABELS "integration;browser" TIMEOUT 600)
  # Three agents and a browser on two cores: not beside the other end-to-end runs.
  set_tests_properties(browser.viewer PROPERTIES RUN_SERIAL TRUE)
endif()

# The fleet in real containers (Podman): the image from this build's
# binaries, the server and three agents on a container network, faults; the
# shipped manifests; the database volume full; 50 robots and 20 viewers;
# three shards behind HAProxy (deploy/shards/).
# Skips with one line where Podman cannot run (deploy/containers-setup.sh).
if(NOT SONOMAP_SANITIZE AND SONOMAP_PYTHON3)
  add_test(NAME containers.fleet COMMAND ${SONOMAP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/containers/fleet_test.py --build ${PROJECT_BINARY_DIR})
  add_test(NAME containers.deploy COMMAND ${SONOMAP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/containers/deploy_test.py --build ${PROJECT_BINARY_DIR})
  add_test(NAME containers.disk_full COMMAND ${SONOMAP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/containers/disk_full_test.py --build ${PROJECT_BINARY_DIR})
  add_test(NAME containers.load COMMAND ${SONOMAP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/containers/load_test.py --build ${PROJECT_BINARY_DIR})
  add_test(NAME containers.shards COMMAND ${SONOMAP_PYTHON3} ${PROJECT_SOURCE_DIR}/tests/containers/shards_test.py --build ${PROJECT_BINARY_DIR})
  # One at a time (they build and tag one image, and the deploy test
  # publishes port 8080), beside the other tests.
  set_tests_properties(containers.fleet containers.deploy containers.disk_full containers.load containers.shards PROPERTIES LABELS "integration;containers"
                       TIMEOUT 1800 RESOURCE_LOCK podman SKIP_RETURN_CODE 77)
endif()

if(SONOMAP_FUZZ)
  add_subdirectory(fuzz)
endif()

# What each long test costs (seconds alone on 2 cores, 2026-12-24), so that
# ctest -j starts them first on a clean clone too, as it does once it has
# measured them (Testing/Temporary/CTestCostData.txt): otherwise CI's run
# ends with the serial container tests alone on the machine.
foreach(cost IN ITEMS accuracy.generated:210 accuracy.sessions:85 containers.fleet:85 containers.deploy:60
                      containers.load:55 containers.shards:150 browser.viewer:35 accuracy.intensity_bars:25 containers.disk_full:15
                      security.matrix:15 accuracy.raytrace_bars:10 security.tls:6)
  string(REPLACE ":" ";" pair ${cost})
  list(GET pair 0 name)
  list(GET pair 1 seconds)
  if(TEST ${name})
    set_tests_properties(${name} PROPERTIES COST ${seconds})
  endif()
endforeach()
