# ts_firmware_bridge: the FPGA1394/QLA wire protocol: register facts, CRC, packet codec, block
# layouts, the board model and the UDP board emulator (the plant interface it drives is declared
# here and implemented by hal/mock). May use io (UDP) and std only.
add_library(ts_firmware_bridge STATIC
  src/codec.cpp
  src/block_layout.cpp
  src/qla_board.cpp
  src/board_emulator.cpp
  src/port.cpp)
target_include_directories(ts_firmware_bridge PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ts_firmware_bridge PUBLIC ts_io)
ts_target_defaults(ts_firmware_bridge)
