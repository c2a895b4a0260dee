# ts_hal_canopen: the motion platform over CANopen: SDO client and the CiA 402 master behind
# hal::MotionStage (CanopenStage), on SocketCAN or on the bench's simulated drives.
add_library(ts_hal_canopen STATIC src/sdo_client.cpp src/stage.cpp)
target_include_directories(ts_hal_canopen PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ts_hal_canopen PUBLIC ts_hal ts_io)
ts_target_defaults(ts_hal_canopen)
