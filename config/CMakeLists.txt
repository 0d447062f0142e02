# canyon_config: canyond's YAML configuration as typed options (and the logging set-up it drives).
find_package(yaml-cpp REQUIRED)
find_package(spdlog REQUIRED)
file(GLOB canyon_config_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(canyon_config STATIC ${canyon_config_sources})
canyon_layer(canyon_config config)
# integrity.overbound_table's default, compiled in from its CSV (re-generated when it changes).
set(CANYON_DEFAULT_OVERBOUND_FILE config/integrity/overbound_sim_canyon1_lidar_classes.csv)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
             ${PROJECT_SOURCE_DIR}/${CANYON_DEFAULT_OVERBOUND_FILE})
file(READ ${PROJECT_SOURCE_DIR}/${CANYON_DEFAULT_OVERBOUND_FILE} CANYON_DEFAULT_OVERBOUND_CSV)
configure_file(default_overbound_table.cc.in
               ${CMAKE_CURRENT_BINARY_DIR}/default_overbound_table.cc @ONLY)
target_sources(canyon_config PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/default_overbound_table.cc)
# yaml-cpp 0.7's CMake package exports the plain target name "yaml-cpp".
target_link_libraries(canyon_config PUBLIC canyon_core yaml-cpp spdlog::spdlog)

# The example configuration, the CAN database and the DDS types go where integrators look.
include(GNUInstallDirs)
# FULL_SYSCONFDIR is /etc for the packaging prefix /usr (GNUInstallDirs), as canyond.service expects.
install(FILES canyond.yaml DESTINATION ${CMAKE_INSTALL_FULL_SYSCONFDIR}/canyon)
install(FILES canyon.dbc canyon_types.idl cyclonedds-loopback.xml
        DESTINATION ${CMAKE_INSTALL_DATADIR}/canyon)
# The sky camera's U-net (estimator.camera_model_path's default).
install(FILES models/skyseg_unet.onnx DESTINATION ${CMAKE_INSTALL_DATADIR}/canyon/models)
