# ts_io: files, formats and raw transports. May use kernels (types), OpenCV and std.
add_library(ts_io STATIC src/errors.cpp src/crc32.cpp src/recording.cpp src/scan_record.cpp src/json_output.cpp src/udp.cpp src/image_files.cpp src/calibration.cpp src/can.cpp src/canopen.cpp src/csv.cpp src/hand_eye_file.cpp src/probe_file.cpp src/plan_file.cpp src/dvrk_tool.cpp src/dvrk_io_config.cpp src/report.cpp src/process.cpp)
target_include_directories(ts_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ts_io PUBLIC ts_kernels nlohmann_json::nlohmann_json ${OpenCV_LIBS})
target_include_directories(ts_io SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
ts_target_defaults(ts_io)
