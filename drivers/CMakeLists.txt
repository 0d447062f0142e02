# canyon_drivers: bytes -> typed messages (pure parsers) and the thin I/O sources around them.
file(GLOB_RECURSE canyon_drivers_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(canyon_drivers STATIC ${canyon_drivers_sources})
target_link_libraries(canyon_drivers PUBLIC canyon_core ZLIB::ZLIB)
