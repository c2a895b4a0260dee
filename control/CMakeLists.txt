# ts_control: executive, estimators, servoing, arm control, calibration. Sees HAL interfaces only
# (never a backend, firmware_bridge or io). Sources arrive with their issues.
add_library(ts_control INTERFACE)
target_link_libraries(ts_control INTERFACE ts_kernels ts_hal Eigen3::Eigen)
