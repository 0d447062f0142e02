cmake_minimum_required(VERSION 3.25)
project(canyon VERSION 0.1.0 LANGUAGES CXX C)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CANYON_SHARED_DATA "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH
    "Folder with the recorded data sets (../shared/data); tests that need it skip when absent")
option(CANYON_ASSERTIONS "Keep assert() in optimised builds" ON)
option(CANYON_BUILD_TESTS "Build the GoogleTest suite" ON)
option(CANYON_BUILD_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(CANYON_BUILD_BENCH "Build Google Benchmark targets" ON)
option(CANYON_SANITIZE "Build with address + undefined sanitizers" OFF)

if(CANYON_ASSERTIONS)
  string(REPLACE "-DNDEBUG" "" CMAKE_CXX_FLAGS_RELEASE "${CMAKE_CXX_FLAGS_RELEASE}")
  string(REPLACE "-DNDEBUG" "" CMAKE_CXX_FLAGS_RELWITHDEBINFO "${CMAKE_CXX_FLAGS_RELWITHDEBINFO}")
endif()
if(CANYON_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
add_compile_options(-Wall -Wextra -Wpedantic)

list(APPEND CMAKE_MODULE_PATH /usr/share/cmake/geographiclib)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(GeographicLib REQUIRED)
find_package(ZLIB REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(Threads REQUIRED)

# Layering by include path: core < drivers < config < daemon < tools < tests. A target sees only
# its own top-level folder (through a folder of the build holding one symbolic link to it) and
# those of the targets it links, so `#include "daemon/..."` in core/ or `#include "tests/..."` in
# tools/ does not compile. Tests (and the fuzz targets) see the whole tree.
function(canyon_layer target folder)
  set(root ${CMAKE_BINARY_DIR}/layers/${folder})
  if(NOT EXISTS ${root}/${folder})
    file(MAKE_DIRECTORY ${root})
    file(CREATE_LINK ${CMAKE_SOURCE_DIR}/${folder} ${root}/${folder} SYMBOLIC)
  endif()
  target_include_directories(${target} PUBLIC ${root})
endfunction()

add_subdirectory(core)
add_subdirectory(drivers)
if(EXISTS ${CMAKE_SOURCE_DIR}/config/CMakeLists.txt)
  add_subdirectory(config)  # canyon_config: typed options from YAML
endif()
add_subdirectory(daemon)
add_subdirectory(tools)

if(CANYON_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
