# A project outside the mocap tree that uses the installed client library:
#   cmake -S . -B build -DCMAKE_PREFIX_PATH=<mocap prefix> && cmake --build build
cmake_minimum_required(VERSION 3.20)
project(mocap_consumer LANGUAGES CXX)

find_package(mocap REQUIRED)

add_executable(part-pose ../part_pose.cpp)
target_link_libraries(part-pose PRIVATE mocap::client)
