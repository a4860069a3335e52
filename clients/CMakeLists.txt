# The client library for live consumers, installed with a CMake package (find_package(mocap)).
add_library(mocap_client src/client.cpp)
add_library(mocap::client ALIAS mocap_client)
target_include_directories(mocap_client PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(mocap_client PUBLIC mocap::net PRIVATE mocap_warnings)
set_target_properties(mocap_client PROPERTIES POSITION_INDEPENDENT_CODE ON EXPORT_NAME client)

add_executable(mocap-part-pose examples/part_pose.cpp)
target_link_libraries(mocap-part-pose PRIVATE mocap::client mocap_warnings)
