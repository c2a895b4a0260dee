# ts_kernels: pure compute on views (no I/O, no threads, no allocation in hot paths).
# It also owns the project's core vocabulary (ts/core: images, poses, status, rates) because it is
# the lowest layer and every other layer may include it.
add_library(ts_kernels STATIC
  src/core/pose.cpp
  src/dispatch.cpp
  src/color/gray.cpp
  src/geometry/delaunay.cpp
  src/geometry/cloud.cpp
  src/geometry/rigid.cpp
  src/geometry/surface_point.cpp
  src/stereo/elas_kernels.cpp
  src/stereo/elas.cpp
  src/stereo/disparity_refine.cpp
  src/tracking/optical_flow.cpp
  src/tracking/median_flow.cpp
  src/tracking/appearance.cpp)
target_include_directories(ts_kernels
  PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(ts_kernels PUBLIC Eigen3::Eigen hwy::hwy)
ts_target_defaults(ts_kernels)
# The ELAS kernels are bit-exact across targets, float plane and parabola arithmetic included: no
# implicit multiply-add contraction on the FMA targets (GCC contracts by default in C++).
set_source_files_properties(src/stereo/elas_kernels.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
