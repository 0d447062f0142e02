# canyon_config: canyond's YAML configuration as typed options (and the logging set-up it drives).
find_package(yaml-cpp REQUIRED)
find_package(spdlog REQUIRED)
file(GLOB canyon_config_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(canyon_config STATIC ${canyon_config_sources})
canyon_layer(canyon_config config)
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
