# One GoogleTest executable per tests/unit/*_test.cc, registered with ctest.
find_package(GTest REQUIRED)
include(GoogleTest)

file(GLOB canyon_unit_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*_test.cc)
foreach(test_source ${canyon_unit_tests})
  get_filename_component(test_name ${test_source} NAME_WE)
  add_executable(${test_name} ${test_source})
  # A test named after a driver folder (ubx_*_test, velodyne_*_test ...) links only that driver,
  # so each parser's tests build on their own; every other test links everything.
  string(REGEX MATCH "^(io|nmea|ubx|rtcm3|velodyne|xsens|camera)_" driver_prefix ${test_name})
  if(driver_prefix)
    string(REGEX REPLACE "_$" "" driver_folder ${driver_prefix})
  endif()
  if(driver_prefix AND TARGET canyon_drivers_${driver_folder})
    target_link_libraries(${test_name} PRIVATE canyon_drivers_${driver_folder} canyon_core
                                               GTest::gtest GTest::gtest_main)
  else()
    target_link_libraries(${test_name} PRIVATE canyon_tools_lib canyon_drivers canyon_core
                                               GTest::gtest GTest::gtest_main)
  endif()
  target_compile_definitions(${test_name} PRIVATE
    CANYON_SHARED_DATA="${CANYON_SHARED_DATA}"
    CANYON_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data"
    CANYON_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  gtest_discover_tests(${test_name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endforeach()

if(CANYON_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()
