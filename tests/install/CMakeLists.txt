# The installed CMake package works for a project outside the tree: install the build tree,
# find_package(mocap), build clients/examples/consumer, run it (see find_package.sh).
set(consumer_args -DCMAKE_CXX_COMPILER=${CMAKE_CXX_COMPILER})
if(MOCAP_SANITIZE)
  # The installed static libraries are instrumented: whoever links them needs the runtimes.
  list(APPEND consumer_args -DCMAKE_EXE_LINKER_FLAGS=-fsanitize=address,undefined)
endif()
add_test(NAME test_install_find_package
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/find_package.sh ${CMAKE_COMMAND}
                 ${PROJECT_BINARY_DIR} ${consumer_args})
set_tests_properties(test_install_find_package PROPERTIES TIMEOUT 300 LABELS install)
