# canyon_core: the pure maths. No threads, sockets, files or clocks; links no I/O library.
file(GLOB_RECURSE canyon_core_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(canyon_core STATIC ${canyon_core_sources})
canyon_layer(canyon_core core)
target_link_libraries(canyon_core PUBLIC Eigen3::Eigen Ceres::ceres ${GeographicLib_LIBRARIES}
                                         nanoflann::nanoflann)
target_include_directories(canyon_core SYSTEM PUBLIC ${GeographicLib_INCLUDE_DIRS})
