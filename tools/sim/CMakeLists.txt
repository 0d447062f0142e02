# canyon_sim: the urban-canyon physics simulator (scene, GNSS ray tracing, LiDAR and IMU models,
# RINEX/pcap/Xbus writers). Independent of core/lidar and core/nlos by design.
find_package(yaml-cpp REQUIRED)
file(GLOB canyon_sim_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
if(canyon_sim_sources)
  add_library(canyon_sim STATIC ${canyon_sim_sources})
  canyon_layer(canyon_sim tools)
  target_link_libraries(canyon_sim PUBLIC canyon_drivers canyon_core yaml-cpp)
  # `canyon sim --preset NAME` finds config/scenarios of this source tree, and
  # ${CANYON_SHARED_DATA}/ in scenario paths defaults to the build's shared-data folder.
  set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/sim_outputs.cc PROPERTIES
    COMPILE_DEFINITIONS
    "CANYON_SOURCE_DIR=\"${PROJECT_SOURCE_DIR}\";CANYON_DEFAULT_SHARED_DATA=\"${CANYON_SHARED_DATA}\"")
else()
  add_library(canyon_sim INTERFACE)
endif()
