# ts_firmware_bridge: the FPGA1394/QLA wire protocol (register facts, CRC; codec, port and board
# emulator arrive with their issues). May use io (UDP) and std only.
add_library(ts_firmware_bridge STATIC src/crc.cpp)
target_include_directories(ts_firmware_bridge PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ts_firmware_bridge PUBLIC ts_io)
ts_target_defaults(ts_firmware_bridge)
