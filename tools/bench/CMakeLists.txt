# Benchmarks (Google Benchmark) comparing canyon with RTKLIB in the same run.
find_package(benchmark REQUIRED)
add_executable(bench_spp bench_spp.cc)
target_link_libraries(bench_spp PRIVATE canyon_drivers benchmark::benchmark)
target_compile_definitions(bench_spp PRIVATE
  CANYON_SHARED_DATA="${CANYON_SHARED_DATA}"
  CANYON_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")

# UBX parser throughput over the recorded u-blox logs.
add_executable(bench_ubx bench_ubx.cc)
target_link_libraries(bench_ubx PRIVATE canyon_drivers benchmark::benchmark)
target_compile_definitions(bench_ubx PRIVATE CANYON_SHARED_DATA="${CANYON_SHARED_DATA}")

# RTCM 3 framer scan time over 9 MiB of adversarial preamble bytes (linear resync, issue 21).
add_executable(bench_rtcm3 bench_rtcm3.cc)
target_link_libraries(bench_rtcm3 PRIVATE canyon_drivers benchmark::benchmark)

# UBX stream framer scan time over 9 MiB of adversarial UBX / RTCM3 sync bytes (issue 21).
add_executable(bench_ubx_resync bench_ubx_resync.cc)
target_link_libraries(bench_ubx_resync PRIVATE canyon_drivers benchmark::benchmark)

# Velodyne decode throughput as a multiple of real time.
add_executable(bench_velodyne bench_velodyne.cc)
target_link_libraries(bench_velodyne PRIVATE canyon_drivers benchmark::benchmark)
target_compile_definitions(bench_velodyne PRIVATE CANYON_SHARED_DATA="${CANYON_SHARED_DATA}")

# WLS stage throughput in process (no start-up, no RINEX parsing).
add_executable(bench_wls bench_wls.cc)
target_link_libraries(bench_wls PRIVATE canyon_tools_lib canyon_drivers canyon_core
                      benchmark::benchmark)
target_compile_definitions(bench_wls PRIVATE CANYON_SHARED_DATA="${CANYON_SHARED_DATA}")

# Protection levels (solution separation) per epoch.
add_executable(bench_integrity bench_integrity.cc)
target_link_libraries(bench_integrity PRIVATE canyon_core benchmark::benchmark)

# Daemon runtime: end-to-end latency (last input byte -> sink) in a real-time replay.
if(TARGET canyon_daemon)
  add_executable(bench_daemon_latency bench_daemon_latency.cc)
  target_link_libraries(bench_daemon_latency PRIVATE canyon_daemon canyon_dds_types canyon_drivers
                                                     canyon_core)
  target_compile_definitions(bench_daemon_latency PRIVATE
    CANYON_SHARED_DATA="${CANYON_SHARED_DATA}"
    CANYON_MODEL_DIR="${PROJECT_SOURCE_DIR}/config/models")
endif()

# LiDAR sliding-window map update per HDL-32E-size scan (deskew, ground, ICP, insert/evict).
if(TARGET canyon_core)
  add_executable(bench_swm bench_swm.cc)
  target_link_libraries(bench_swm PRIVATE canyon_core benchmark::benchmark)
endif()

# NLOS detection + reflector correction on a 1 M-point map (seed Eq. 3-6), one core.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench_nlos.cc)
  add_executable(bench_nlos bench_nlos.cc)
  target_link_libraries(bench_nlos PRIVATE canyon_core benchmark::benchmark)
endif()

# Simulated HDL-32E: CPU seconds per simulated second (ray casting, encoding, pcap writing).
if(TARGET canyon_sim)
  add_executable(bench_sim_lidar bench_sim_lidar.cc)
  target_link_libraries(bench_sim_lidar PRIVATE canyon_sim canyon_drivers canyon_core
                        benchmark::benchmark)
endif()

# RTK speed: canyon solve --mode rtk against rnx2rtkp -p 2 on the same files.
if(TARGET canyon_core)
  add_executable(bench_rtk bench_rtk.cc)
  target_link_libraries(bench_rtk PRIVATE canyon_drivers benchmark::benchmark)
  target_compile_definitions(bench_rtk PRIVATE
    CANYON_SHARED_DATA="${CANYON_SHARED_DATA}"
    CANYON_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
endif()

# Fusion window update (IMU + GNSS position factors, marginalization) on the simulated canyon 1.
if(TARGET canyon_sim)
  add_executable(bench_fusion bench_fusion.cc)
  target_link_libraries(bench_fusion PRIVATE canyon_sim canyon_core)
  target_compile_definitions(bench_fusion PRIVATE
    CANYON_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

# Seed A's LIO update (deskew, matching, IMU + LiDAR window, map) on the simulated canyon 1.
if(TARGET canyon_sim)
  add_executable(bench_lio bench_lio.cc)
  target_link_libraries(bench_lio PRIVATE canyon_tools_lib canyon_sim canyon_core)
  target_compile_definitions(bench_lio PRIVATE
    CANYON_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    CANYON_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
endif()

# Seed B's tightly coupled GNSS-RTK / visual / inertial window update on a simulated canyon-1
# slice, with rnx2rtkp -p 2 on the same files (smoke test: tests/CMakeLists.txt).
if(TARGET canyon_sim)
  add_executable(bench_gvio bench_gvio.cc)
  target_link_libraries(bench_gvio PRIVATE canyon_tools_lib canyon_config canyon_sim canyon_drivers
                                           canyon_core benchmark::benchmark)
  target_compile_definitions(bench_gvio PRIVATE
    CANYON_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    CANYON_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(bench_gvio canyon)
endif()

# The benchmarks are tools: they see tools/ (vs_rtklib.h, street_drive.h, the simulator's street).
foreach(bench bench_spp bench_ubx bench_ubx_resync bench_rtcm3 bench_velodyne bench_wls bench_daemon_latency bench_swm bench_nlos
              bench_sim_lidar bench_rtk bench_fusion bench_lio bench_integrity bench_gvio)
  if(TARGET ${bench})
    canyon_layer(${bench} tools)
  endif()
endforeach()

# Sky segmentation per frame on one core (U-net through OpenCV dnn, Otsu-blue), p50/p99.
if(TARGET canyon_vision_cv)
  add_executable(bench_skyseg bench_skyseg.cc)
  target_link_libraries(bench_skyseg PRIVATE canyon_vision_cv canyon_core opencv_imgcodecs
                                             benchmark::benchmark)
  target_compile_definitions(bench_skyseg PRIVATE
    CANYON_SHARED_DATA="${CANYON_SHARED_DATA}"
    CANYON_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  canyon_layer(bench_skyseg tools)
endif()
