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
  src/adapt.cpp
  src/labeler.cpp
  src/perturb.cpp
  src/synth.cpp
  src/synth_model.cpp
  src/eval.cpp
  src/jsonl.cpp
  src/args.cpp
)
add_library(mocap::common ALIAS mocap_common)
target_include_directories(mocap_common PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(mocap_common PUBLIC nlohmann_json::nlohmann_json PRIVATE mocap_warnings)
target_link_libraries(mocap_common INTERFACE mocap_warnings)
set_target_properties(mocap_common PROPERTIES POSITION_INDEPENDENT_CODE ON)
