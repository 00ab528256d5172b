# `cmake --install build --prefix P`: the physics and the C++ client library as a CMake package
# (find_package(SafetyMap CONFIG): SafetyMap::core, SafetyMap::client) and as pkg-config files
# (safetymap-core, safetymap-client). docs/clients.md.
#
# Static archives, each one file: libsafetymap-core.a holds every core/ library's objects,
# libsafetymap-client.a the client library's and the generated proto code's. An installed
# package then needs no run-time path and cannot load a mismatched copy of itself; the generated
# messages register once, in the program that links them. The objects are those of the build
# (position independent for executables, as Debian's compiler makes them by default; configure
# with -DCMAKE_POSITION_INDEPENDENT_CODE=ON to link them into a shared library).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(SAFETYMAP_INSTALL_INCLUDEDIR ${CMAKE_INSTALL_INCLUDEDIR}/safetymap)
set(SAFETYMAP_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/SafetyMap)

# The libraries that safetymap_core bundles (core/CMakeLists.txt), and safetymap_common below them.
get_target_property(core_parts safetymap_core INTERFACE_LINK_LIBRARIES)
list(PREPEND core_parts safetymap_common)
list(REMOVE_DUPLICATES core_parts)
set(core_objects)
foreach(part IN LISTS core_parts)
  list(APPEND core_objects $<TARGET_OBJECTS:${part}>)
endforeach()
add_library(safetymap_core_package STATIC ${core_objects})
set_target_properties(safetymap_core_package PROPERTIES OUTPUT_NAME safetymap-core
                      EXPORT_NAME core LINKER_LANGUAGE CXX)
target_include_directories(safetymap_core_package INTERFACE
                           $<INSTALL_INTERFACE:${SAFETYMAP_INSTALL_INCLUDEDIR}>)
target_compile_features(safetymap_core_package INTERFACE cxx_std_20)
target_link_libraries(safetymap_core_package INTERFACE Eigen3::Eigen nlohmann_json::nlohmann_json
  Threads::Threads $<LINK_ONLY:PkgConfig::URDFDOM> $<LINK_ONLY:NLopt::nlopt>)

add_library(safetymap_client_package STATIC $<TARGET_OBJECTS:safetymap_client>
                                            $<TARGET_OBJECTS:safetymap_proto>)
set_target_properties(safetymap_client_package PROPERTIES OUTPUT_NAME safetymap-client
                      EXPORT_NAME client LINKER_LANGUAGE CXX)
target_include_directories(safetymap_client_package INTERFACE
                           $<INSTALL_INTERFACE:${SAFETYMAP_INSTALL_INCLUDEDIR}>)
target_compile_features(safetymap_client_package INTERFACE cxx_std_20)
target_link_libraries(safetymap_client_package INTERFACE gRPC::grpc++ protobuf::libprotobuf)

install(TARGETS safetymap_core_package safetymap_client_package EXPORT SafetyMapTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})

# Headers under include/safetymap/, with the paths the sources use ("core/...",
# "safetymap/v1/...", "client/library/client.hpp").
install(DIRECTORY ${PROJECT_SOURCE_DIR}/core/ DESTINATION ${SAFETYMAP_INSTALL_INCLUDEDIR}/core
        FILES_MATCHING PATTERN "*.hpp")
install(FILES ${PROJECT_BINARY_DIR}/generated/core/common/version.hpp
        DESTINATION ${SAFETYMAP_INSTALL_INCLUDEDIR}/core/common)
install(DIRECTORY ${PROJECT_BINARY_DIR}/proto/gen/ DESTINATION ${SAFETYMAP_INSTALL_INCLUDEDIR}
        FILES_MATCHING PATTERN "*.pb.h")
install(FILES ${PROJECT_SOURCE_DIR}/client/library/client.hpp
        DESTINATION ${SAFETYMAP_INSTALL_INCLUDEDIR}/client/library)
# The API itself, for clients in other languages.
install(DIRECTORY ${PROJECT_SOURCE_DIR}/proto/ DESTINATION ${CMAKE_INSTALL_DATADIR}/safetymap/proto
        FILES_MATCHING PATTERN "*.proto")

install(EXPORT SafetyMapTargets NAMESPACE SafetyMap:: DESTINATION ${SAFETYMAP_INSTALL_CMAKEDIR})
configure_package_config_file(${CMAKE_CURRENT_LIST_DIR}/SafetyMapConfig.cmake.in
  ${PROJECT_BINARY_DIR}/package/SafetyMapConfig.cmake
  INSTALL_DESTINATION ${SAFETYMAP_INSTALL_CMAKEDIR})
# 0.x: a minor version may break the API.
write_basic_package_version_file(${PROJECT_BINARY_DIR}/package/SafetyMapConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/package/SafetyMapConfig.cmake
              ${PROJECT_BINARY_DIR}/package/SafetyMapConfigVersion.cmake
        DESTINATION ${SAFETYMAP_INSTALL_CMAKEDIR})

# pkg-config files relative to their own place (${pcfiledir}), so any --prefix works.
file(RELATIVE_PATH SAFETYMAP_PC_TO_PREFIX /prefix/${CMAKE_INSTALL_LIBDIR}/pkgconfig /prefix)
foreach(pc IN ITEMS safetymap-core safetymap-client)
  configure_file(${CMAKE_CURRENT_LIST_DIR}/${pc}.pc.in ${PROJECT_BINARY_DIR}/package/${pc}.pc @ONLY)
  install(FILES ${PROJECT_BINARY_DIR}/package/${pc}.pc
          DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
endforeach()
