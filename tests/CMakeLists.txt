# One GoogleTest executable per tests/unit/*_test.cc, registered with ctest.
find_package(GTest REQUIRED)
include(GoogleTest)

# The product's code (the libraries the tests link) is built at the build type's level (-O3 in
# Release), the test sources themselves at -O1 with small-function inlining: 38 % less compile
# time per test (rinex_test 8.7 -> 5.4 s; the tests are half of CI's compile time), and Eigen in
# test bodies still inlines. GCC takes the last -O. (The fuzz build, Clang, is untouched.)
# At -O1 GCC 12 reports std::string's operator+ on a literal as out of bounds or overflowing
# (-Warray-bounds, -Wstringop-overflow: GCC PR 105651, fixed in 13): off for the test sources,
# which build strings that way.
set(canyon_test_compile_options
    "$<$<AND:$<CONFIG:Release>,$<CXX_COMPILER_ID:GNU>>:-O1;-finline-small-functions>"
    "$<$<AND:$<CXX_COMPILER_ID:GNU>,$<VERSION_LESS:$<CXX_COMPILER_VERSION>,13>>:-Wno-array-bounds;-Wno-stringop-overflow>")
set(canyon_test_definitions
    CANYON_SHARED_DATA="${CANYON_SHARED_DATA}"
    CANYON_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data"
    CANYON_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")

# One precompiled header (support/test_pch.h: GoogleTest, Eigen, std) built once with the tests'
# flags and reused by every test source: 2-3.5 s less per test source on this machine. A source
# whose flags differ would parse the headers as text (GCC checks, -Winvalid-pch says so).
add_library(canyon_test_pch OBJECT support/test_pch.cc)
target_link_libraries(canyon_test_pch PRIVATE Eigen3::Eigen GTest::gtest)
target_compile_options(canyon_test_pch PRIVATE ${canyon_test_compile_options})
target_compile_definitions(canyon_test_pch PRIVATE ${canyon_test_definitions})
target_precompile_headers(canyon_test_pch PRIVATE support/test_pch.h)

file(GLOB canyon_unit_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*_test.cc)
foreach(test_source ${canyon_unit_tests})
  get_filename_component(test_name ${test_source} NAME_WE)
  add_executable(${test_name} ${test_source})
  target_precompile_headers(${test_name} REUSE_FROM canyon_test_pch)
  # A test named after a driver folder (ubx_*_test, velodyne_*_test ...) links only that driver,
  # so each parser's tests build on their own; every other test links everything.
  string(REGEX MATCH "^(io|nmea|ubx|rtcm3|velodyne|xsens|camera)_" driver_prefix ${test_name})
  if(driver_prefix)
    string(REGEX REPLACE "_$" "" driver_folder ${driver_prefix})
  endif()
  if(test_name MATCHES "^vision_skyseg")
    # Sky segmentation: core + the OpenCV dnn target (and imgcodecs to read the test images).
    target_link_libraries(${test_name} PRIVATE canyon_vision_cv canyon_core opencv_imgcodecs
                                               GTest::gtest GTest::gtest_main)
    target_compile_definitions(${test_name} PRIVATE
      CANYON_MODEL_DIR="${PROJECT_SOURCE_DIR}/config/models")
  elseif(driver_prefix AND TARGET canyon_drivers_${driver_folder})
    target_link_libraries(${test_name} PRIVATE canyon_drivers_${driver_folder} canyon_core
                                               GTest::gtest GTest::gtest_main)
  else()
    target_link_libraries(${test_name} PRIVATE canyon_tools_lib canyon_sim canyon_daemon
                                               canyon_drivers canyon_core GTest::gtest GTest::gtest_main)
    if(TARGET canyon_config)
      target_link_libraries(${test_name} PRIVATE canyon_config)
    endif()
  endif()
  target_include_directories(${test_name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_options(${test_name} PRIVATE ${canyon_test_compile_options})
  target_compile_definitions(${test_name} PRIVATE ${canyon_test_definitions})
  gtest_discover_tests(${test_name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endforeach()

if(CANYON_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()

# The xsens JSON decoder (tools/lib) is tested against the xsens driver alone, so that test
# does not wait for the other drivers that canyon_tools_lib links.
if(TARGET xsens_decode_json_test)
  target_sources(xsens_decode_json_test PRIVATE ${PROJECT_SOURCE_DIR}/tools/lib/decode_xsens.cc)
  target_include_directories(xsens_decode_json_test PRIVATE ${PROJECT_SOURCE_DIR})
endif()

# The NMEA JSON decoder (tools/lib) is tested against the nmea driver alone, likewise.
if(TARGET nmea_decode_json_test)
  target_sources(nmea_decode_json_test PRIVATE ${PROJECT_SOURCE_DIR}/tools/lib/decode_nmea.cc)
  target_include_directories(nmea_decode_json_test PRIVATE ${PROJECT_SOURCE_DIR})
endif()

# The live daemon tests run canyond on a pty (the serial source's termios path).
foreach(t daemon_faults_test daemon_ntrip_errors_test daemon_rtk_live_test)
  if(TARGET ${t} AND TARGET canyond)
    add_dependencies(${t} canyond)
  endif()
endforeach()

# Every command the README shows is built and answers --help (tests/support/readme_commands_test.sh).
add_test(NAME readme_commands
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/support/readme_commands_test.sh
                 ${PROJECT_SOURCE_DIR}/README.md ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})

# An independent DDS subscriber for the daemon tests: C against Cyclone's C API, with its own types
# generated by idlc from config/canyon_types.idl (not canyon-listen, not the daemon's copy).
find_package(CycloneDDS 0.10 REQUIRED)
idlc_generate(TARGET canyon_idl_test_types FILES ${PROJECT_SOURCE_DIR}/config/canyon_types.idl)
add_executable(dds_sat_subscriber support/dds_subscriber/dds_sat_subscriber.c)
target_link_libraries(dds_sat_subscriber PRIVATE canyon_idl_test_types CycloneDDS::ddsc)
if(TARGET daemon_gnss_outage_test)
  add_dependencies(daemon_gnss_outage_test canyond canyon)
endif()
if(TARGET daemon_rtk_canyon_test)
  add_dependencies(daemon_rtk_canyon_test canyond canyon)
endif()
if(TARGET daemon_seeda_replay_test)
  add_dependencies(daemon_seeda_replay_test dds_sat_subscriber canyond canyon)
endif()
if(TARGET daemon_sat_counts_test)
  add_dependencies(daemon_sat_counts_test dds_sat_subscriber canyond canyon)
endif()
if(TARGET daemon_can_bench_test)
  add_dependencies(daemon_can_bench_test canyond canyon)
endif()
if(TARGET daemon_latency_stats_test)
  add_dependencies(daemon_latency_stats_test canyond canyon)
endif()

# bench_gvio on a 14 s canyon-1 slice: it runs, measures and prints its numbers (no timing check:
# --no-fail; the targets are the benchmark's, on a full run).
if(TARGET bench_gvio)
  add_test(NAME bench_gvio_smoke COMMAND bench_gvio --seconds 14 --no-fail
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(bench_gvio_smoke PROPERTIES
    PASS_REGULAR_EXPRESSION "window update p50 [0-9.]+ ms, p99 [0-9.]+ ms, max [0-9.]+ ms.*rnx2rtkp"
    TIMEOUT 60)
endif()

# The camera-model test checks core/vision against cv::fisheye (calib3d), an independent
# implementation of the Kannala-Brandt model; core itself links no OpenCV.
if(TARGET vision_fisheye_camera_test)
  find_package(OpenCV 4 REQUIRED COMPONENTS core calib3d)
  target_link_libraries(vision_fisheye_camera_test PRIVATE ${OpenCV_LIBS})
  target_include_directories(vision_fisheye_camera_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
endif()
# The pinhole model is checked against cv::projectPoints and the UrbanNav file through
# cv::FileStorage; the forward-camera simulator's reprojection through cv::projectPoints too.
foreach(t vision_pinhole_camera_test sim_forward_camera_test)
  if(TARGET ${t})
    find_package(OpenCV 4 REQUIRED COMPONENTS core calib3d)
    target_link_libraries(${t} PRIVATE ${OpenCV_LIBS})
    target_include_directories(${t} SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  endif()
endforeach()
# The held-out simulator renders come from `canyon sim --fisheye`.
if(TARGET vision_skyseg_sim_test)
  add_dependencies(vision_skyseg_sim_test canyon)
endif()
if(TARGET daemon_camera_replay_test)
  add_dependencies(daemon_camera_replay_test dds_sat_subscriber canyond canyon)
endif()
