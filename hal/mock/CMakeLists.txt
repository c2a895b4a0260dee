# ts_hal_mock: the bench world (phantom, renderer, PSM plant behind simulated boards, ultrasound,
# CiA 402 drives, faults). Today: the PSM actuator plant behind the board plant interface and the
# simulated CiA 402 drives of the motion platform.
add_library(ts_hal_mock STATIC src/actuator_plant.cpp src/simulated_drives.cpp)
target_include_directories(ts_hal_mock PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
find_package(Threads REQUIRED)
target_link_libraries(ts_hal_mock PUBLIC ts_hal ts_firmware_bridge ts_io ${OpenCV_LIBS} Threads::Threads)
ts_target_defaults(ts_hal_mock)
