# Examples of the installed package (docs/clients.md), built out of tree against it:
#   cmake -S examples/cpp -B build-examples -DCMAKE_PREFIX_PATH=<install prefix>
cmake_minimum_required(VERSION 3.25)
project(safetymap_examples LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(SafetyMap 0.1 CONFIG REQUIRED)

# The physics in a control loop, no server.
add_executable(control_loop control_loop.cpp)
target_link_libraries(control_loop PRIVATE SafetyMap::core)

# A trajectory checked through safetymapd (CheckTrajectory): the velocity scaling factor.
add_executable(check_trajectory check_trajectory.cpp)
target_link_libraries(check_trajectory PRIVATE SafetyMap::client)
