# hjspar_solver: the level-set solver on its own (no track, no simulator).
add_library(hjspar_solver STATIC
  src/grid.cpp
  src/solver.cpp
  src/solver_control_affine_1d.cpp
  src/solver_control_affine_2d.cpp
  src/solver_control_affine_3d.cpp
  src/solver_control_affine_4d.cpp
  src/solver_control_affine_5d.cpp
  src/solver_double_integrator.cpp
  src/solver_dubins_car.cpp
  src/solver_dubins_car_planes.cpp
  src/solver_kinematic_car.cpp
  src/solver_kinematic_car_planes.cpp
  src/solver_kinematic_car_disturbed.cpp)
target_include_directories(hjspar_solver PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(hjspar_solver PUBLIC hjspar_options)
