# ts_hal_qla: hal::ArmIO over the FPGA1394/QLA boards' UDP protocol (firmware_bridge's Port).
add_library(ts_hal_qla STATIC src/qla_arm_io.cpp)
target_include_directories(ts_hal_qla PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ts_hal_qla PUBLIC ts_hal ts_firmware_bridge)
ts_target_defaults(ts_hal_qla)
