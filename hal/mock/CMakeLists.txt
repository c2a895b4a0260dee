# ts_hal_mock: the bench world (phantom, renderer, PSM plant behind simulated boards, ultrasound,
# CiA 402 drives, faults). Today: the PSM actuator plant behind the board plant interface.
add_library(ts_hal_mock STATIC src/actuator_plant.cpp)
target_include_directories(ts_hal_mock PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ts_hal_mock PUBLIC ts_hal ts_firmware_bridge ${OpenCV_LIBS})
ts_target_defaults(ts_hal_mock)
