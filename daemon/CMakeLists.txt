# canyon_daemon: threads, queues, the estimator loop, publishers and systemd integration.
file(GLOB canyon_daemon_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/runtime/*.cc)  # runtime/: source threads, estimator loop
list(FILTER canyon_daemon_sources EXCLUDE REGEX ".*/main\\.cc$")
if(canyon_daemon_sources)
  add_library(canyon_daemon STATIC ${canyon_daemon_sources})
  canyon_layer(canyon_daemon daemon)
  target_link_libraries(canyon_daemon PUBLIC canyon_drivers canyon_core canyon_vision_cv)
endif()

find_package(PkgConfig REQUIRED)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
target_link_libraries(canyon_daemon PUBLIC PkgConfig::SYSTEMD Threads::Threads)
add_executable(canyond main.cc)
target_link_libraries(canyond PRIVATE canyon_daemon CLI11::CLI11)

# Options from /etc/canyon/canyond.yaml (config/).
if(TARGET canyon_config)
  target_link_libraries(canyon_daemon PUBLIC canyon_config)
endif()

# DDS: C types generated from config/canyon_types.idl by Cyclone's idlc. idlc_generate makes an
# INTERFACE library whose sources would be compiled into every consumer, so they are compiled
# once into canyon_dds_types and the generated header's folder is exported from there.
find_package(CycloneDDS 0.10 REQUIRED)
idlc_generate(TARGET canyon_idl_generated FILES ${PROJECT_SOURCE_DIR}/config/canyon_types.idl)
add_library(canyon_dds_types STATIC)
target_link_libraries(canyon_dds_types PRIVATE canyon_idl_generated PUBLIC CycloneDDS::ddsc)
target_include_directories(canyon_dds_types PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(canyon_daemon PUBLIC canyon_dds_types)

# Install: binary, systemd unit (ExecStart rewritten to the install path), sysusers entry and
# example configuration (config/CMakeLists.txt). The unit's paths are fixed at configure time:
# package with -DCMAKE_INSTALL_PREFIX=/usr (binary /usr/sbin/canyond, config /etc/canyon).
include(GNUInstallDirs)
install(TARGETS canyond RUNTIME DESTINATION ${CMAKE_INSTALL_SBINDIR})
file(READ ${PROJECT_SOURCE_DIR}/systemd/canyond.service canyon_unit_text)
string(REPLACE "/usr/sbin/canyond" "${CMAKE_INSTALL_FULL_SBINDIR}/canyond" canyon_unit_text
               "${canyon_unit_text}")
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/canyond.service "${canyon_unit_text}")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
             ${PROJECT_SOURCE_DIR}/systemd/canyond.service)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/canyond.service
        DESTINATION lib/systemd/system)
install(FILES ${PROJECT_SOURCE_DIR}/systemd/canyond.sysusers
        DESTINATION lib/sysusers.d RENAME canyond.conf)

# Fuzz builds (tools/run-fuzz.sh): instrument the config and daemon libraries too, and give the
# config/CAN fuzz targets (created later in tests/fuzz) the libraries they exercise.
if(CANYON_BUILD_FUZZ)
  foreach(lib canyon_config canyon_daemon canyon_dds_types)
    if(TARGET ${lib})
      target_compile_options(${lib} PRIVATE -fsanitize=fuzzer-no-link,address,undefined
                                            -fno-omit-frame-pointer -g)
      target_link_options(${lib} INTERFACE -fsanitize=address,undefined)
    endif()
  endforeach()
  function(canyon_link_daemon_fuzz_targets)
    if(TARGET config_yaml_fuzz)
      target_link_libraries(config_yaml_fuzz PRIVATE canyon_config)
    endif()
    if(TARGET can_candump_fuzz)
      target_link_libraries(can_candump_fuzz PRIVATE canyon_daemon)
    endif()
  endfunction()
  cmake_language(DEFER DIRECTORY ${PROJECT_SOURCE_DIR} CALL canyon_link_daemon_fuzz_targets)
endif()
