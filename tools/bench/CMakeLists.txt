# Benchmarks (Google Benchmark) comparing canyon with RTKLIB in the same run.
find_package(benchmark REQUIRED)
add_executable(bench_spp bench_spp.cc)
target_link_libraries(bench_spp PRIVATE canyon_drivers benchmark::benchmark)
target_compile_definitions(bench_spp PRIVATE
  CANYON_SHARED_DATA="${CANYON_SHARED_DATA}"
  CANYON_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
