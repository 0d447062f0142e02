# canyon_core: the pure maths. No threads, sockets, files or clocks; links no I/O library.
file(GLOB_RECURSE canyon_core_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
# vision/cv/ is the OpenCV-backed half of vision/ (dnn sky segmentation): its own target below.
list(FILTER canyon_core_sources EXCLUDE REGEX "/vision/cv/")
add_library(canyon_core STATIC ${canyon_core_sources})
canyon_layer(canyon_core core)
target_link_libraries(canyon_core PUBLIC Eigen3::Eigen Ceres::ceres ${GeographicLib_LIBRARIES})
target_include_directories(canyon_core SYSTEM PUBLIC ${GeographicLib_INCLUDE_DIRS})

# canyon_vision_cv: the U-net sky segmenter on OpenCV dnn (core, imgproc, dnn; no videoio, no
# imgcodecs), so canyon_core keeps its short dependency list.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc dnn)
file(GLOB canyon_vision_cv_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/vision/cv/*.cc)
add_library(canyon_vision_cv STATIC ${canyon_vision_cv_sources})
target_link_libraries(canyon_vision_cv PUBLIC canyon_core opencv_core opencv_imgproc opencv_dnn)
target_include_directories(canyon_vision_cv SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
