add_subdirectory(uploader)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/vehicle_sim/CMakeLists.txt)
  add_subdirectory(vehicle_sim)
endif()
