add_subdirectory(mocap)
