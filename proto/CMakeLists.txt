# One library with the whole contract, linked by every service and client.
set(PROTO_FILES
  grpc/health/v1/health.proto
  semedge/v1/ingest.proto
  semedge/v1/map.proto
  semedge/v1/submap.proto
)
add_library(semedge_proto STATIC ${PROTO_FILES})
add_library(semedge::proto ALIAS semedge_proto)
target_link_libraries(semedge_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
# Generated code, and the hand-written headers beside the .proto files (semedge/v1/metadata.h).
target_include_directories(semedge_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
protobuf_generate(TARGET semedge_proto LANGUAGE cpp IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})
protobuf_generate(TARGET semedge_proto LANGUAGE grpc
  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR})
