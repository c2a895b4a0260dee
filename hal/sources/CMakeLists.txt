# ts_hal_sources: stereo sources for deployment and offline work (V4L2, video files, image
# sequences, scan recordings) behind hal::StereoCamera.
add_library(ts_hal_sources STATIC src/stereo_sources.cpp src/ultrasound_sources.cpp)
target_include_directories(ts_hal_sources PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ts_hal_sources PUBLIC ts_hal ts_io ${OpenCV_LIBS})
ts_target_defaults(ts_hal_sources)
