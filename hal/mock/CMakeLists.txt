# ts_hal_mock: the bench world: the phantom scene and its stereo renderer, the PSM actuator plant
# behind the board plant interface, the simulated CiA 402 drives of the motion platform, and the
# ultrasound probe sampling its seeded scatterer volume.
add_library(ts_hal_mock STATIC src/actuator_plant.cpp src/simulated_drives.cpp src/scene.cpp src/stereo_renderer.cpp
                         src/bench_world.cpp src/shading.cpp src/ultrasound_sim.cpp src/mock_arm_io.cpp src/psm_plant.cpp)
target_include_directories(ts_hal_mock PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
find_package(Threads REQUIRED)
target_link_libraries(ts_hal_mock PUBLIC ts_hal ts_firmware_bridge ts_io ${OpenCV_LIBS} Threads::Threads)
# The default phantom texture is a frame of the shared in-vivo clip kept in tests/data.
target_compile_definitions(ts_hal_mock PRIVATE TS_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
ts_target_defaults(ts_hal_mock)
