# canyon_drivers: bytes -> typed messages (pure parsers) and the thin I/O sources around them.
# Each sub-folder is its own static library (canyon_drivers_<folder>) so that a parser and its
# tests build alone; canyon_drivers is the aggregate the daemon and tools link.
find_package(PkgConfig REQUIRED)
pkg_check_modules(SERIALPORT REQUIRED IMPORTED_TARGET libserialport)
pkg_check_modules(PCAP REQUIRED IMPORTED_TARGET libpcap)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio)

set(canyon_driver_folders io common nmea ubx rtcm3 velodyne xsens camera)
add_library(canyon_drivers INTERFACE)
foreach(folder ${canyon_driver_folders})
  file(GLOB_RECURSE sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*.cc)
  if(NOT sources)
    continue()
  endif()
  add_library(canyon_drivers_${folder} STATIC ${sources})
  canyon_layer(canyon_drivers_${folder} drivers)
  target_link_libraries(canyon_drivers_${folder} PUBLIC canyon_core)
  if(NOT folder STREQUAL "io")
    target_link_libraries(canyon_drivers_${folder} PUBLIC canyon_drivers_io)
  endif()
  target_link_libraries(canyon_drivers INTERFACE canyon_drivers_${folder})
endforeach()

# The UBX framer recognises RTCM3 frames in a u-blox stream with the RTCM3 driver's CRC-24Q.
target_link_libraries(canyon_drivers_ubx PUBLIC canyon_drivers_rtcm3)
target_link_libraries(canyon_drivers_io PUBLIC ZLIB::ZLIB PkgConfig::SERIALPORT PkgConfig::PCAP)
if(TARGET canyon_drivers_camera)
  target_link_libraries(canyon_drivers_camera PUBLIC ${OpenCV_LIBS})
  target_include_directories(canyon_drivers_camera SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
endif()
