# ts_hal_mock: the bench world (phantom, renderer, PSM plant behind simulated boards, ultrasound,
# CiA 402 drives, faults). Its sources arrive with the bench-world issues; until then the target
# only carries the dependencies, so apps and tests can link it already.
add_library(ts_hal_mock INTERFACE)
target_link_libraries(ts_hal_mock INTERFACE ts_hal ${OpenCV_LIBS})
