# hjspar_sim: the racing simulator (cars, scenery, camera, L2R race rules, rollouts and the
# bird's-eye view). Uses the track layer and, through it, the solver's KinematicCar.
add_library(hjspar_sim STATIC
  src/birdseye.cpp
  src/camera.cpp
  src/car.cpp
  src/car_dynamic.cpp
  src/car_kinematic.cpp
  src/car_params.cpp
  src/race.cpp
  src/scene.cpp)
target_include_directories(hjspar_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(hjspar_sim PUBLIC hjspar_track)
