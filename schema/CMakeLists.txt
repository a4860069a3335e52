# The wire format: flatc generates the C++ header into the build tree at build time.
set(generated ${CMAKE_CURRENT_BINARY_DIR}/mocap_generated.h)
add_custom_command(
  OUTPUT ${generated}
  COMMAND flatbuffers::flatc --cpp --scoped-enums -o ${CMAKE_CURRENT_BINARY_DIR}
          ${CMAKE_CURRENT_SOURCE_DIR}/mocap.fbs
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/mocap.fbs
  COMMENT "flatc: schema/mocap.fbs"
  VERBATIM)
add_custom_target(mocap_schema_generate DEPENDS ${generated})

add_library(mocap_schema INTERFACE)
add_library(mocap::schema ALIAS mocap_schema)
add_dependencies(mocap_schema mocap_schema_generate)
set_target_properties(mocap_schema PROPERTIES EXPORT_NAME schema)
target_include_directories(mocap_schema INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(mocap_schema INTERFACE flatbuffers::flatbuffers)
install(TARGETS mocap_schema EXPORT mocapTargets)
install(FILES ${generated} mocap.fbs DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
