#!/usr/bin/env bash
# A Python gRPC client (Debian's python3-grpcio, stubs generated from proto/ by
# python3-grpc-tools) calls GetTile and GetEdges.
# Usage: python_client_test.sh BIN_DIR PROTO_DIR      Exit 77 (skip) without grpc_tools.
BIN_DIR=$1
PROTO_DIR=$2
PY=/usr/bin/python3
"$PY" -c "import grpc, grpc_tools.protoc" 2> /dev/null || { echo "python3-grpcio / python3-grpc-tools missing: skipped"; exit 77; }
command -v curl > /dev/null || { echo "curl missing: skipped"; exit 77; }
source "$(dirname "$0")/client_test_env.sh"
mkdir -p "$WORK/stubs"
"$PY" -m grpc_tools.protoc -I "$PROTO_DIR" --python_out="$WORK/stubs" --grpc_python_out="$WORK/stubs" \
  "$PROTO_DIR/semedge/v1/submap.proto" "$PROTO_DIR/semedge/v1/map.proto"
PYTHONPATH="$WORK/stubs" "$PY" "$(dirname "$0")/python_client_test.py" "$TILES_GRPC"
