# rpc/: the wire layer shared by safetymapd and its clients, above proto/ and engine/.
#   safetymap_rpc  proto <-> core / engine conversions, the service's method table from its
#                  descriptor, gRPC status code names and gRPC runtime settings
add_library(safetymap_rpc convert.cpp convert_trajectory.cpp convert_view.cpp methods.cpp)
target_link_libraries(safetymap_rpc PUBLIC safetymap_proto safetymap_engine gRPC::grpc++
                      absl::synchronization)
safetymap_warnings(safetymap_rpc)
