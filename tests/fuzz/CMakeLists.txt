# libFuzzer targets, one per tests/fuzz/*_fuzz.cc (configure with clang and -DCANYON_BUILD_FUZZ=ON).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "CANYON_BUILD_FUZZ needs clang for libFuzzer: "
                      "CC=clang-14 CXX=clang++-14 cmake -S . -B build-fuzz -DCANYON_BUILD_FUZZ=ON")
endif()

set(canyon_fuzz_sanitizers address,undefined)
# The parsers under test are instrumented too, so libFuzzer sees their coverage and the
# sanitizers check their memory accesses; everything linking them gets the runtimes.
set(canyon_fuzz_instrumented canyon_core)
foreach(folder io common nmea ubx rtcm3 velodyne xsens camera)
  list(APPEND canyon_fuzz_instrumented canyon_drivers_${folder})
endforeach()
foreach(lib ${canyon_fuzz_instrumented})
  if(TARGET ${lib})
    target_compile_options(${lib} PRIVATE -fsanitize=fuzzer-no-link,${canyon_fuzz_sanitizers}
                                          -fno-omit-frame-pointer -g)
    target_link_options(${lib} INTERFACE -fsanitize=${canyon_fuzz_sanitizers})
  endif()
endforeach()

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
