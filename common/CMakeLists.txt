add_library(mocap_common
  src/geometry.cpp
  src/trial.cpp
  src/trc.cpp
  src/c3d.cpp
  src/parts.cpp
  src/model.cpp
  src/calibrate.cpp
  src/distance_table.cpp
  src/search.cpp
  src/select.cpp
  src/labeler.cpp
  src/perturb.cpp
  src/synth.cpp
  src/synth_model.cpp
  src/eval.cpp
  src/jsonl.cpp
  src/args.cpp
  src/wire.cpp
  src/config.cpp
)
add_library(mocap::common ALIAS mocap_common)
target_include_directories(mocap_common PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(mocap_common PUBLIC nlohmann_json::nlohmann_json mocap_schema
                                   PRIVATE mocap_warnings)
set_target_properties(mocap_common PROPERTIES POSITION_INDEPENDENT_CODE ON)

# Messaging and process helpers of the services (ZeroMQ lives here, never in mocap_common).
add_library(mocap_net src/net.cpp src/process.cpp src/service.cpp)
add_library(mocap::net ALIAS mocap_net)
target_link_libraries(mocap_net PUBLIC mocap_common cppzmq PRIVATE mocap_warnings)
set_target_properties(mocap_net PROPERTIES POSITION_INDEPENDENT_CODE ON)
