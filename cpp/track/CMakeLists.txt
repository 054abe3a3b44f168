# hjspar_track: track geometry, the segment index and the circuit value lookup (uses the solver's
# grids and interpolation). Eigen (header-only) solves the spline systems inside spline.cpp.
add_library(hjspar_track STATIC
  src/closed_curve.cpp
  src/segment_index.cpp
  src/spline.cpp
  src/track.cpp
  src/track_csv.cpp
  src/track_value.cpp)
target_include_directories(hjspar_track PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(hjspar_track PUBLIC hjspar_solver PRIVATE Eigen3::Eigen)
