# ts_control: executive, estimators, servoing, arm control, calibration. Sees HAL interfaces only
# (never a backend, firmware_bridge or io).
add_library(ts_control STATIC src/tissue_tracker.cpp src/marker_tracker.cpp src/hand_eye.cpp src/pose_history.cpp src/servoing.cpp src/executive.cpp src/joint_pid.cpp src/psm_kinematics.cpp src/psm_servo.cpp src/vision_supervisor.cpp src/scan_sequence.cpp src/psm_arm.cpp)
target_include_directories(ts_control PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
find_package(Threads REQUIRED)
target_link_libraries(ts_control PUBLIC ts_kernels ts_hal Eigen3::Eigen Threads::Threads ${OpenCV_LIBS})
target_include_directories(ts_control SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
ts_target_defaults(ts_control)
