# The physics: one small library per concept, each depending only on those below it.

add_library(safetymap_common common/error.cpp common/cpu.cpp common/demand.cpp common/number_text.cpp
  common/json.cpp common/utf8.cpp)
# core/common/version.hpp: the version of project(safetymap VERSION ...), for --version.
configure_file(common/version.hpp.in ${PROJECT_BINARY_DIR}/generated/core/common/version.hpp @ONLY)
target_include_directories(safetymap_common PUBLIC ${PROJECT_SOURCE_DIR}
  ${PROJECT_BINARY_DIR}/generated)
target_link_libraries(safetymap_common PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json)
safetymap_warnings(safetymap_common)

add_library(safetymap_model model/model.cpp model/rigid_inertia.cpp model/urdf_loader.cpp
  model/link_shapes.cpp)
target_sources(safetymap_model PRIVATE model/workspace.cpp)
target_link_libraries(safetymap_model PUBLIC safetymap_common PRIVATE PkgConfig::URDFDOM)
safetymap_warnings(safetymap_model)

# Collision meshes read and reduced to convex hulls where the files are (the CLI, not the
# server): assimp reads STL, COLLADA and OBJ, qhull's reentrant C library takes the hulls.
find_package(assimp REQUIRED)
find_package(Qhull REQUIRED)
add_library(safetymap_mesh model/mesh_hull.cpp)
target_link_libraries(safetymap_mesh PUBLIC safetymap_model PRIVATE assimp::assimp Qhull::qhull_r)
safetymap_warnings(safetymap_mesh)

add_library(safetymap_kinematics kinematics/kinematics.cpp)
target_link_libraries(safetymap_kinematics PUBLIC safetymap_model)
safetymap_warnings(safetymap_kinematics)

add_library(safetymap_dynamics dynamics/dynamics.cpp)
target_link_libraries(safetymap_dynamics PUBLIC safetymap_kinematics)
safetymap_warnings(safetymap_dynamics)

add_subdirectory(velocity)
add_subdirectory(biomech)

add_library(safetymap_payload payload/payload.cpp payload/payload_shape.cpp)
target_link_libraries(safetymap_payload PUBLIC safetymap_dynamics safetymap_biomech)
safetymap_warnings(safetymap_payload)

# Everything above, for applications.
add_library(safetymap_core INTERFACE)
target_link_libraries(safetymap_core INTERFACE safetymap_model safetymap_kinematics
  safetymap_dynamics safetymap_payload safetymap_velocity safetymap_biomech)

add_library(safetymap_safety_map safety_map/safety_map.cpp safety_map/codec.cpp safety_map/payload_map.cpp)
target_link_libraries(safetymap_safety_map PUBLIC safetymap_dynamics safetymap_velocity
  safetymap_payload safetymap_biomech Threads::Threads)
safetymap_warnings(safetymap_safety_map)
target_link_libraries(safetymap_core INTERFACE safetymap_safety_map)
add_subdirectory(refine)
target_link_libraries(safetymap_core INTERFACE safetymap_refine)
