# Command-line front ends. tools/lib holds the testable parts (formats, statistics, plotting).
find_package(CLI11 CONFIG REQUIRED)
file(GLOB canyon_tools_lib_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/lib/*.cc)
add_library(canyon_tools_lib STATIC ${canyon_tools_lib_sources})
target_link_libraries(canyon_tools_lib PUBLIC canyon_drivers canyon_core)
# Seed-A parameter file (tools/lib/lidar_aiding.cc).
find_package(yaml-cpp REQUIRED)
target_link_libraries(canyon_tools_lib PRIVATE yaml-cpp)

add_subdirectory(sim)

file(GLOB canyon_cli_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/canyon/*.cc)
add_executable(canyon ${canyon_cli_sources})
target_link_libraries(canyon PRIVATE canyon_tools_lib canyon_sim CLI11::CLI11)

if(CANYON_BUILD_BENCH)
  add_subdirectory(bench)
endif()
