cmake_minimum_required(VERSION 3.18)
project(hjspar LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(HJSPAR_NATIVE_ARCH "Optimise for the building machine's CPU (-march=native); turn off for portable wheels" ON)
# scikit-build-core defines SKBUILD=2, which option() would store as OFF: test it with if().
if(SKBUILD)
  option(HJSPAR_BUILD_PYTHON "Build the pybind11 extension hjspar._core" ON)
else()
  option(HJSPAR_BUILD_PYTHON "Build the pybind11 extension hjspar._core" OFF)
endif()
option(HJSPAR_BUILD_BENCH "Build the C++ benchmark binaries in bench/" ON)

find_package(Python 3.10 COMPONENTS Interpreter Development.Module)

# Eigen: Debian's libeigen3-dev, or the PyPI package cmeel-eigen, which installs a CMake prefix
# named cmeel.prefix next to the `cmeel` package (also inside pip's isolated build environment).
if(Python_Interpreter_FOUND)
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -c
            "import cmeel, pathlib; print(pathlib.Path(cmeel.__file__).resolve().parent.parent / 'cmeel.prefix')"
    OUTPUT_VARIABLE HJSPAR_CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(HJSPAR_CMEEL_PREFIX AND EXISTS "${HJSPAR_CMEEL_PREFIX}")
    list(APPEND CMAKE_PREFIX_PATH "${HJSPAR_CMEEL_PREFIX}")
  endif()
endif()
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

find_package(OpenMP COMPONENTS CXX)
if(NOT OpenMP_CXX_FOUND)
  message(WARNING "OpenMP not found: hjspar builds single-threaded")
endif()

# Compile flags and OpenMP shared by every part of the core and what links it (bindings, bench).
add_library(hjspar_options INTERFACE)
if(OpenMP_CXX_FOUND)
  target_link_libraries(hjspar_options INTERFACE OpenMP::OpenMP_CXX)
endif()
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(hjspar_options INTERFACE -O3 -fno-math-errno -Wall -Wextra)
  if(HJSPAR_NATIVE_ARCH)
    include(CheckCXXCompilerFlag)
    check_cxx_compiler_flag(-march=native HJSPAR_HAS_MARCH_NATIVE)
    if(HJSPAR_HAS_MARCH_NATIVE)
      target_compile_options(hjspar_options INTERFACE -march=native)
    endif()
    # 256-bit vectors: the solver's lines are short (tens of nodes), and on AVX-512 machines
    # 512-bit loops spend more in their remainders than they gain (measured in bench/).
    check_cxx_compiler_flag(-mprefer-vector-width=256 HJSPAR_HAS_PREFER_256)
    if(HJSPAR_HAS_PREFER_256)
      target_compile_options(hjspar_options INTERFACE -mprefer-vector-width=256)
    endif()
  endif()
endif()

# The C++ core in three layers, each a static library that links only the one below it:
# hjspar_solver (grids, dynamics, schemes, the level-set solve, interpolation)
#   <- hjspar_track (track geometry, segments, the circuit value lookup)
#   <- hjspar_sim (cars, scenery, camera, L2R race rules).
add_subdirectory(cpp/solver)
add_subdirectory(cpp/track)
add_subdirectory(cpp/sim)

if(HJSPAR_BUILD_PYTHON)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core
    cpp/bindings/module.cpp
    cpp/bindings/register_dynamics.cpp
    cpp/bindings/register_grid.cpp
    cpp/bindings/register_sim.cpp
    cpp/bindings/register_solver.cpp
    cpp/bindings/register_track.cpp
    cpp/bindings/register_track_value.cpp
    cpp/bindings/register_vehicle.cpp)
  target_link_libraries(_core PRIVATE hjspar_solver hjspar_track hjspar_sim)
  install(TARGETS _core LIBRARY DESTINATION hjspar)
  # The bundled circuits travel inside the package (hjspar.tracks looks there first).
  install(DIRECTORY track_data/ DESTINATION hjspar/track_data FILES_MATCHING PATTERN "*.csv" PATTERN "*.md")
endif()

if(HJSPAR_BUILD_BENCH)
  # Each benchmark links only the layer it measures.
  add_executable(solver_bench bench/solver_bench.cpp)
  target_link_libraries(solver_bench PRIVATE hjspar_solver)
  add_executable(track_bench bench/track_bench.cpp)
  target_link_libraries(track_bench PRIVATE hjspar_track)
  add_executable(sim_bench bench/sim_bench.cpp)
  target_link_libraries(sim_bench PRIVATE hjspar_sim)
endif()
