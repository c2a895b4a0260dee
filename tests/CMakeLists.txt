# Catch2 (v2, Debian's catch2 package) tests, one executable per layer, each test case registered
# with CTest through catch_discover_tests.
find_package(Catch2 2 REQUIRED)
include(Catch)

add_library(ts_test_main OBJECT support/catch_main.cpp)
target_link_libraries(ts_test_main PUBLIC Catch2::Catch2)

set(TS_TEST_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/data)

# ts_add_test_suite(<name> SOURCES ... LIBS ...)
function(ts_add_test_suite name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES} $<TARGET_OBJECTS:ts_test_main>)
  target_link_libraries(${name} PRIVATE Catch2::Catch2 ${ARG_LIBS})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/support)
  target_compile_definitions(${name} PRIVATE TS_TEST_DATA_DIR="${TS_TEST_DATA_DIR}")
  ts_target_defaults(${name})
  catch_discover_tests(${name} TEST_PREFIX "${name}:" PROPERTIES TIMEOUT 300)
endfunction()

ts_add_test_suite(test_kernels
  SOURCES kernels/test_image.cpp kernels/test_pose.cpp kernels/test_status.cpp kernels/test_color.cpp
          kernels/stereo/test_elas_accuracy.cpp kernels/stereo/test_elas_kernels.cpp
          kernels/stereo/test_disparity_refine.cpp
          kernels/geometry/test_delaunay.cpp kernels/geometry/test_cloud.cpp kernels/geometry/test_rigid.cpp
          kernels/tracking/test_optical_flow.cpp kernels/tracking/test_median_flow.cpp kernels/tracking/test_appearance.cpp
  LIBS ts_kernels ${OpenCV_LIBS})
ts_add_test_suite(test_firmware_bridge
  SOURCES firmware_bridge/test_qla_registers.cpp firmware_bridge/test_crc.cpp firmware_bridge/test_codec.cpp
          firmware_bridge/test_block_layout.cpp firmware_bridge/test_qla_board.cpp
          firmware_bridge/test_board_emulator.cpp firmware_bridge/test_fuzz_regressions.cpp firmware_bridge/test_port.cpp
  LIBS ts_firmware_bridge ts_hal_mock)
ts_add_test_suite(test_io
  SOURCES io/test_io_basics.cpp io/test_image_files.cpp io/test_calibration.cpp io/test_can.cpp io/test_canopen.cpp io/test_csv.cpp io/test_hand_eye_file.cpp io/test_plan_file.cpp io/test_dvrk_tool.cpp io/test_dvrk_io_config.cpp io/test_report.cpp io/test_recording.cpp
  LIBS ts_io)
ts_add_test_suite(test_hal
  SOURCES hal/test_clock.cpp hal/test_lifecycle.cpp hal/test_motion.cpp hal/mock/test_actuator_plant.cpp hal/mock/test_bench_world.cpp hal/mock/test_ultrasound_sim.cpp hal/mock/test_mock_arm_io.cpp hal/mock/test_psm_plant.cpp
          hal/canopen/test_sdo_client.cpp hal/canopen/test_stage.cpp hal/qla/test_qla_arm_io.cpp hal/sources/test_stereo_sources.cpp hal/sources/test_ultrasound_sources.cpp
  LIBS ts_hal ts_hal_mock ts_hal_canopen ts_hal_qla ts_hal_sources)
ts_add_test_suite(test_control
  SOURCES control/test_executive.cpp control/test_joint_pid.cpp control/test_psm_kinematics.cpp control/test_psm_servo.cpp control/test_vision_supervisor.cpp control/test_tissue_tracker.cpp control/test_marker_tracker.cpp control/test_hand_eye.cpp control/test_pose_history.cpp control/test_servoing.cpp control/test_scan_sequence.cpp control/test_psm_arm.cpp control/test_psm_arm_wire.cpp
  LIBS ts_control ts_hal_mock ts_hal_qla ts_apps_dvrk)

add_subdirectory(cli)

# Fuzzing (tests/fuzz): the seed writer is always built; the libFuzzer target needs clang
# (scripts/fuzz.sh configures a separate build with TS_BUILD_FUZZ=ON).
add_executable(make_fuzz_seeds fuzz/make_seeds.cpp)
target_link_libraries(make_fuzz_seeds PRIVATE ts_firmware_bridge)
ts_target_defaults(make_fuzz_seeds)
if(TS_BUILD_FUZZ)
  add_executable(fuzz_codec fuzz/fuzz_codec.cpp)
  target_include_directories(fuzz_codec PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/support)
  target_compile_options(fuzz_codec PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_codec PRIVATE -fsanitize=fuzzer)
  target_link_libraries(fuzz_codec PRIVATE ts_firmware_bridge)
  ts_target_defaults(fuzz_codec)
endif()
