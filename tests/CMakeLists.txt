find_package(doctest REQUIRED)
include(doctest)  # doctest_discover_tests: one CTest test per TEST_CASE

# Two test mains: the engine's tests link the engine and the lab only (no ZeroMQ, FlatBuffers or
# JSON: tests/layers checks it), every other test links the whole tool.
set(test_dirs
  MOCAP_DATA_DIR="${PROJECT_SOURCE_DIR}/data"
  MOCAP_MODELS_DIR="${PROJECT_SOURCE_DIR}/models"
  MOCAP_DEPLOY_DIR="${PROJECT_SOURCE_DIR}/deploy"
  MOCAP_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
add_library(mocap_test_main_engine STATIC test_main.cpp)
target_link_libraries(mocap_test_main_engine PUBLIC doctest::doctest mocap::lab)
target_compile_definitions(mocap_test_main_engine PUBLIC ${test_dirs})
add_library(mocap_test_main STATIC test_main.cpp)
target_link_libraries(mocap_test_main PUBLIC doctest::doctest mocap_tool mocap::protocols)
target_compile_definitions(mocap_test_main PUBLIC ${test_dirs})

# mocap_add_test(<name> <source> MAIN <test main> [TIMEOUT s] [LABELS l...] [SERIAL]): one doctest
# executable per unit; each of its TEST_CASEs is a CTest test named "<name>:<case>", with the
# timeout (120 s by default) and labels given. SERIAL: never beside another test (the end-to-end
# tests start many processes each and hold deadlines).
function(mocap_add_test name source)
  cmake_parse_arguments(ARG "SERIAL" "MAIN;TIMEOUT" "LABELS" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 120)
  endif()
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ${ARG_MAIN} mocap_warnings)
  set(properties TIMEOUT ${ARG_TIMEOUT})
  if(ARG_SERIAL)
    list(APPEND properties RUN_SERIAL TRUE)
  endif()
  doctest_discover_tests(${name} TEST_PREFIX "${name}:" PROPERTIES ${properties})
  # doctest's script sets LABELS last (from test suites): labels go on in a script of their own,
  # included after it, over the list of the tests it found.
  if(ARG_LABELS)
    set(labels_file ${CMAKE_CURRENT_BINARY_DIR}/${name}_labels.cmake)
    file(WRITE ${labels_file}
         "if(${name}_TESTS)\n  set_tests_properties(\${${name}_TESTS} PROPERTIES LABELS \"${ARG_LABELS}\")\nendif()\n")
    set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${labels_file})
  endif()
endfunction()

# Unit tests of the engine and the lab.
file(GLOB engine_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/engine/test_*.cpp)
foreach(src ${engine_tests})
  get_filename_component(name ${src} NAME_WE)
  mocap_add_test(${name} ${src} MAIN mocap_test_main_engine)
endforeach()

# Unit tests of the other layers and of the tool's commands.
file(GLOB unit_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/test_*.cpp)
foreach(src ${unit_tests})
  get_filename_component(name ${src} NAME_WE)
  mocap_add_test(${name} ${src} MAIN mocap_test_main)
endforeach()

# Integration tests: real processes on loopback, started by the test from build/bin. Their
# deadlines, waits and rates are scaled by MOCAP_TEST_TIME_SCALE (e2e.hpp): ThreadSanitizer
# slows the services 5-15x. Tests that assert on deadlines of a few tens of milliseconds are
# labelled timing: the sanitizer builds (2-10 times slower) leave them out (scripts/sanitize.sh,
# -LE timing).
if(MOCAP_TSAN)
  set(default_scale 10)
else()
  set(default_scale 1)
endif()
set(MOCAP_TEST_TIME_SCALE ${default_scale} CACHE STRING "slowdown the end-to-end tests allow for")
set(timing_tests test_faults test_multihost_netns test_overload)
file(GLOB e2e_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/e2e/test_*.cpp)
foreach(src ${e2e_tests})
  get_filename_component(name ${src} NAME_WE)
  set(labels e2e)
  if(name IN_LIST timing_tests)
    list(APPEND labels timing)
  endif()
  mocap_add_test(${name} ${src} MAIN mocap_test_main TIMEOUT 300 LABELS ${labels} SERIAL)
  target_compile_definitions(${name} PRIVATE MOCAP_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}"
                                             MOCAP_TEST_TIME_SCALE=${MOCAP_TEST_TIME_SCALE})
  target_link_libraries(${name} PRIVATE mocap::net)
  add_dependencies(${name} mocap mocap-ingest mocap-searcher mocap-selector mocap-sub mocap-vrpn
                   mocap-natnet mocap-view)
endforeach()
# The view's messages (unit) and the service itself (end to end) link its library.
foreach(t test_view test_view_live)
  if(TARGET ${t})
    target_link_libraries(${t} PRIVATE mocap_view_lib)
  endif()
endforeach()
add_subdirectory(install)
add_subdirectory(layers)
add_subdirectory(python)
add_subdirectory(browser)

# The benchmarks, run briefly as smoke tests (no timing is checked; the figures come from full
# runs, see docs/performance.md).
if(MOCAP_BUILD_BENCHMARKS)
  set(bin ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
  add_test(NAME bench_engine_smoke COMMAND ${bin}/bench_engine --benchmark_min_time=0.001)
  add_test(NAME bench_floor_smoke COMMAND ${bin}/bench_floor --workers 3 --rate 240 --duration 1)
  add_test(NAME bench_table1_smoke COMMAND ${bin}/mocap bench table1 --duration 2)
  add_test(NAME bench_pipeline_smoke
           COMMAND ${bin}/mocap bench pipeline --duration 1 --rates 240 --sustain 500
                   --sustain-duration 1)
  add_test(NAME bench_vrpn_smoke COMMAND ${bin}/bench_vrpn --duration 2)
  add_test(NAME bench_natnet_smoke COMMAND ${bin}/bench_natnet --duration 1)
  set_tests_properties(bench_engine_smoke bench_floor_smoke bench_table1_smoke
                       bench_pipeline_smoke bench_vrpn_smoke bench_natnet_smoke
                       PROPERTIES TIMEOUT 300 LABELS bench RUN_SERIAL TRUE)
  if(TARGET bench_scaling)
    add_test(NAME bench_scaling_smoke
             COMMAND ${bin}/bench_scaling --subjects 1,2 --frames 30 --repeat 1)
    set_tests_properties(bench_scaling_smoke PROPERTIES TIMEOUT 300 LABELS bench)
  endif()
  if(MOCAP_PYTHON)
    add_test(NAME bench_two_subjects_smoke
             COMMAND ${MOCAP_PYTHON} ${PROJECT_SOURCE_DIR}/bench/two_subjects.py
                     --mocap ${bin}/mocap --out ${CMAKE_CURRENT_BINARY_DIR}/two_subjects
                     --static ${PROJECT_SOURCE_DIR}/data/hamner_static.trc
                     --trial ${PROJECT_SOURCE_DIR}/data/hamner_running.trc
                     --parts ${PROJECT_SOURCE_DIR}/models/hamner41.parts.json --seeds 7)
    set_tests_properties(bench_two_subjects_smoke PROPERTIES TIMEOUT 300 LABELS bench)
    add_test(NAME bench_two_subjects_pair_smoke
             COMMAND ${MOCAP_PYTHON} ${PROJECT_SOURCE_DIR}/bench/two_subjects.py
                     --mocap ${bin}/mocap --out ${CMAKE_CURRENT_BINARY_DIR}/two_subjects_pair
                     --static ${PROJECT_SOURCE_DIR}/data/hamner_static.trc
                     --trial ${PROJECT_SOURCE_DIR}/data/hamner_running.trc
                     --parts ${PROJECT_SOURCE_DIR}/models/hamner41.parts.json
                     --other-trial ${PROJECT_SOURCE_DIR}/data/qualisys_fullbody.c3d
                     --other-parts ${PROJECT_SOURCE_DIR}/models/qualisys55.parts.json --seeds 7)
    set_tests_properties(bench_two_subjects_pair_smoke PROPERTIES TIMEOUT 300 LABELS bench)
  endif()
endif()

# libFuzzer targets and their replay tests: a separate clang build, see tests/fuzz/CMakeLists.txt.
if(MOCAP_FUZZ)
  add_subdirectory(fuzz)
endif()
add_subdirectory(deploy)
