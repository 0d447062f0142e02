# libFuzzer targets, one per tests/fuzz/*_fuzz.cc (configure with clang and -DCANYON_BUILD_FUZZ=ON).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "CANYON_BUILD_FUZZ needs clang for libFuzzer: "
                      "CC=clang-14 CXX=clang++-14 cmake -S . -B build-fuzz -DCANYON_BUILD_FUZZ=ON")
endif()

set(canyon_fuzz_sanitizers address,undefined)
set(canyon_fuzz_instrument_flags -fsanitize=fuzzer-no-link,${canyon_fuzz_sanitizers}
                                 -fno-omit-frame-pointer -g)
# The parsers under test are instrumented too, so libFuzzer sees their coverage and the
# sanitizers check their memory accesses; everything linking them gets the runtimes.
set(canyon_fuzz_instrumented)
foreach(folder io common nmea ubx rtcm3 velodyne xsens camera)
  list(APPEND canyon_fuzz_instrumented canyon_drivers_${folder})
endforeach()
foreach(lib ${canyon_fuzz_instrumented})
  if(TARGET ${lib})
    target_compile_options(${lib} PRIVATE ${canyon_fuzz_instrument_flags})
    target_link_options(${lib} INTERFACE -fsanitize=${canyon_fuzz_sanitizers})
  endif()
endforeach()
# Of canyon_core only what the fuzzers parse with is instrumented (the GNSS types, RINEX,
# ephemerides, time, geodesy, LAMBDA, PCD). The rest (fusion, estimator, NLOS, integrity, the
# LiDAR pipeline, the RTK filter) is not what a fuzzer tests (config_yaml_fuzz reaches its option
# checks, nothing else does): it is linked uninstrumented, compiled at -O0 without debug
# information. With the sanitizers at -O2 -g the Ceres and Eigen templates of core/fusion and
# core/estimator were over half of the fuzz build (sliding_window.cc alone 84 s against 17 s).
get_target_property(canyon_fuzz_core_sources canyon_core SOURCES)
set(canyon_fuzz_core_parsed ${canyon_fuzz_core_sources})
list(FILTER canyon_fuzz_core_parsed INCLUDE REGEX
     "/core/(common|geo|time|gnss)/[^/]+\\.cc$|/core/gnss/rtk/lambda\\.cc$|/core/lidar/pcd\\.cc$")
set(canyon_fuzz_core_other ${canyon_fuzz_core_sources})
list(REMOVE_ITEM canyon_fuzz_core_other ${canyon_fuzz_core_parsed})
set_source_files_properties(${canyon_fuzz_core_parsed} TARGET_DIRECTORY canyon_core
                            PROPERTIES COMPILE_OPTIONS "${canyon_fuzz_instrument_flags}")
set_source_files_properties(${canyon_fuzz_core_other} TARGET_DIRECTORY canyon_core
                            PROPERTIES COMPILE_OPTIONS "-O0;-g0")
target_link_options(canyon_core INTERFACE -fsanitize=${canyon_fuzz_sanitizers})

file(GLOB canyon_fuzz_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_fuzz.cc)
set(canyon_fuzz_targets)
foreach(fuzz_source ${canyon_fuzz_sources})
  get_filename_component(fuzz_name ${fuzz_source} NAME_WE)
  add_executable(${fuzz_name} ${fuzz_source})
  target_compile_options(${fuzz_name} PRIVATE -fsanitize=fuzzer,${canyon_fuzz_sanitizers}
                                              -fno-sanitize-recover=undefined
                                              -fno-omit-frame-pointer -g)
  target_link_options(${fuzz_name} PRIVATE -fsanitize=fuzzer,${canyon_fuzz_sanitizers})
  target_link_libraries(${fuzz_name} PRIVATE canyon_drivers canyon_core)
  target_include_directories(${fuzz_name} PRIVATE ${PROJECT_SOURCE_DIR})
  list(APPEND canyon_fuzz_targets ${fuzz_name})
endforeach()

# `ninja -C build-fuzz canyon_fuzz` builds every fuzzer and nothing else (tools/run-fuzz.sh).
add_custom_target(canyon_fuzz DEPENDS ${canyon_fuzz_targets})

# runtime_stream_fuzz compiles daemon/runtime/sources.cc, which logs source errors with spdlog.
if(TARGET runtime_stream_fuzz)
  find_package(spdlog REQUIRED)
  target_link_libraries(runtime_stream_fuzz PRIVATE spdlog::spdlog)
endif()
