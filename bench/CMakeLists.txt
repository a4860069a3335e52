# Benchmarks: programs that print figures with units. CI builds them and runs each briefly as a
# smoke test (tests/CMakeLists.txt); the figures in the README come from full runs.
find_package(benchmark REQUIRED)

add_executable(bench_engine bench_engine.cpp)
target_link_libraries(bench_engine PRIVATE mocap::common benchmark::benchmark mocap_warnings)
target_compile_definitions(bench_engine PRIVATE MOCAP_DATA_DIR="${PROJECT_SOURCE_DIR}/data"
                                                MOCAP_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")

add_executable(bench_floor zmq_floor.cpp)
target_link_libraries(bench_floor PRIVATE mocap::net mocap_warnings)
