# ts_hal: device interfaces (ArmIO, StereoCamera, UltrasoundSource, MotionStage, Clock), lifecycle.
add_library(ts_hal STATIC src/arm_io.cpp src/clock.cpp src/lifecycle.cpp src/motion.cpp)
target_include_directories(ts_hal PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ts_hal PUBLIC ts_kernels ts_io ts_firmware_bridge Eigen3::Eigen)
ts_target_defaults(ts_hal)

add_subdirectory(mock)
add_subdirectory(canopen)
add_subdirectory(qla)
add_subdirectory(sources)
