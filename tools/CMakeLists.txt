# Command-line front ends. tools/lib holds the testable parts (formats, statistics, plotting).
find_package(CLI11 CONFIG REQUIRED)
file(GLOB canyon_tools_lib_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/lib/*.cc)
add_library(canyon_tools_lib STATIC ${canyon_tools_lib_sources})
canyon_layer(canyon_tools_lib tools)
# canyon_config: the seed-A parameter file (config/seeda_config.h) that lidar_aiding.h uses;
# canyon_sim: the scene nlos_eval.h traces the reach ceiling on.
target_link_libraries(canyon_tools_lib PUBLIC canyon_drivers canyon_core canyon_config canyon_sim)

add_subdirectory(sim)

file(GLOB canyon_cli_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/canyon/*.cc)
list(FILTER canyon_cli_sources EXCLUDE REGEX "/listen_(cmd|main)\\.cc$")
add_executable(canyon ${canyon_cli_sources})
# candump-decode uses daemon/'s CAN modules. `canyon listen` runs canyon-listen, the one command
# that needs Cyclone DDS, so with --as-needed the tool loads neither DDS (and its iceoryx, TLS)
# nor libsystemd: 12 shared libraries instead of 25 at every start.
# canyon_vision_cv + imgcodecs: `canyon skyseg` (U-net sky masks through OpenCV dnn).
target_link_libraries(canyon PRIVATE canyon_tools_lib canyon_sim canyon_daemon canyon_vision_cv
                                     opencv_imgcodecs CLI11::CLI11)
target_link_options(canyon PRIVATE LINKER:--as-needed)
add_executable(canyon-listen canyon/listen_main.cc canyon/listen_cmd.cc)
target_link_libraries(canyon-listen PRIVATE canyon_daemon canyon_tools_lib CLI11::CLI11)
# `canyon listen` execs canyon-listen: building canyon builds it too.
add_dependencies(canyon canyon-listen)
install(TARGETS canyon canyon-listen RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

if(CANYON_BUILD_BENCH)
  add_subdirectory(bench)
endif()
