"""Calls MapService.GetTile and GetEdges on a semedge-tiles serving the fixture map."""
import sys

import grpc

from semedge.v1 import map_pb2, map_pb2_grpc, submap_pb2


def main(address):
    channel = grpc.insecure_channel(address)
    grpc.channel_ready_future(channel).result(timeout=10)
    stub = map_pb2_grpc.MapServiceStub(channel)

    tile = stub.GetTile(map_pb2.GetTileRequest(z=16, x=34501, y=23013), timeout=10)
    assert len(tile.mvt) > 100, "GetTile: empty MVT"
    for layer in (b"lane_marking", b"drivable_area", b"crosswalk", b"stop_line", b"arrow"):
        assert layer in tile.mvt, f"GetTile: layer {layer} missing"
    assert tile.etag, "GetTile: no etag"

    edges = stub.GetTile(map_pb2.GetTileRequest(z=16, x=34501, y=23013,
                                                format=map_pb2.GetTileRequest.FORMAT_EDGES), timeout=10)
    assert len(edges.edges) == 10, f"GetTile edges: {len(edges.edges)}, expected 10"
    for edge in edges.edges:
        assert len(edge.points) == 8
        assert all(449.0 < p.altitude_m < 452.0 for p in edge.points), "GetTile edges: heights lost"
        assert edge.tile_version == 1

    request = map_pb2.GetEdgesRequest(
        bbox=map_pb2.BoundingBox(min_longitude_deg=9.515, min_latitude_deg=47.130,
                                 max_longitude_deg=9.535, max_latitude_deg=47.145),
        page_size=7)
    pages = list(stub.GetEdges(request, timeout=10))
    total = sum(len(page.edges) for page in pages)
    assert total == 40, f"GetEdges: {total} edges, expected 40"
    assert len(pages) == 6, f"GetEdges: {len(pages)} pages of 7, expected 6"
    assert pages[-1].next_page_token == ""
    ids = [edge.edge_id for page in pages for edge in page.edges]
    assert ids == sorted(set(ids)), "GetEdges: ids repeat or are out of order"

    request = map_pb2.GetEdgesRequest(
        polygon_wkt="POLYGON((9.515 47.130, 9.535 47.130, 9.535 47.145, 9.515 47.145, 9.515 47.130))",
        classes=[submap_pb2.SEMANTIC_CLASS_ARROW], min_confidence=0.9)
    arrows = [edge for page in stub.GetEdges(request, timeout=10) for edge in page.edges]
    assert arrows and all(e.semantic_class == submap_pb2.SEMANTIC_CLASS_ARROW and e.confidence >= 0.9
                          for e in arrows), "GetEdges: filters not applied"

    try:
        stub.GetTile(map_pb2.GetTileRequest(z=16, x=70000, y=0), timeout=10)
        raise AssertionError("GetTile: bad x accepted")
    except grpc.RpcError as error:
        assert error.code() == grpc.StatusCode.INVALID_ARGUMENT, error.code()
        assert error.details().startswith("x:"), error.details()
    try:
        list(stub.GetEdges(map_pb2.GetEdgesRequest(polygon_wkt="POLYGON((1 2"), timeout=10))
        raise AssertionError("GetEdges: bad polygon accepted")
    except grpc.RpcError as error:
        assert error.code() == grpc.StatusCode.INVALID_ARGUMENT, error.code()
        assert "polygon_wkt" in error.details(), error.details()
    print(f"python client: GetTile ({len(tile.mvt)} bytes MVT, {len(edges.edges)} 3D edges), "
          f"GetEdges ({total} edges in {len(pages)} pages), errors as expected")


if __name__ == "__main__":
    main(sys.argv[1])
