#!/usr/bin/env bash
# GDAL (ogrinfo) reads the served vector tile and the GeoJSON: a real MVT and GeoJSON client.
# Usage: ogr_client_test.sh BIN_DIR [PROTO_DIR]     Exit 77 (skip) without ogrinfo.
BIN_DIR=$1
command -v ogrinfo > /dev/null || { echo "ogrinfo (gdal-bin) missing: skipped"; exit 77; }
command -v curl > /dev/null || { echo "curl missing: skipped"; exit 77; }
source "$(dirname "$0")/client_test_env.sh"

# One processing tile at its own zoom: 2 features in each class layer.
curl -sf "$TILES_HTTP/tiles/16/34501/23013.mvt" -o "$WORK/tile.mvt"
ogrinfo -ro -al -so "$WORK/tile.mvt" > "$WORK/mvt.txt" 2>&1 || { grep -E "^(Layer name|Feature Count|Geometry|ERROR)" "$WORK/mvt.txt" >&2; fail "ogrinfo cannot read the MVT"; }
for layer in lane_marking drivable_area crosswalk stop_line arrow; do
  grep -A3 "^Layer name: $layer\$" "$WORK/mvt.txt" | grep -q "^Feature Count: 2$" \
    || { grep -E "^(Layer name|Feature Count|Geometry|ERROR)" "$WORK/mvt.txt" >&2; fail "MVT layer $layer: expected 2 features"; }
done
grep -q "height_m: Real" "$WORK/mvt.txt" || { grep -E "^(Layer name|Feature Count|Geometry|ERROR)" "$WORK/mvt.txt" >&2; fail "MVT: no height_m attribute"; }
# The zoom-14 ancestor holds all four processing tiles: 40 features, read over HTTP by GDAL itself.
ogrinfo -ro -al -so "/vsicurl/$TILES_HTTP/tiles/14/8625/5753.mvt" > "$WORK/parent.txt" 2>&1 \
  || { grep -E "^(Layer name|Feature Count|Geometry|ERROR)" "$WORK/parent.txt" >&2; fail "ogrinfo cannot fetch the parent tile"; }
total=$(grep "^Feature Count:" "$WORK/parent.txt" | awk '{s += $3} END {print s}')
[ "$total" = 40 ] || { grep -E "^(Layer name|Feature Count|Geometry|ERROR)" "$WORK/parent.txt" >&2; fail "parent tile: $total features, expected 40"; }

# GeoJSON of the whole map: 40 3D line strings with their attributes.
curl -sf "$TILES_HTTP/edges.geojson?bbox=9.515,47.130,9.535,47.145" -o "$WORK/edges.geojson"
ogrinfo -ro -al -so "$WORK/edges.geojson" > "$WORK/geojson.txt" 2>&1 || { grep -E "^(Layer name|Feature Count|Geometry|ERROR)" "$WORK/geojson.txt" >&2; fail "ogrinfo cannot read the GeoJSON"; }
grep -q "^Geometry: 3D Line String$" "$WORK/geojson.txt" || { grep -E "^(Layer name|Feature Count|Geometry|ERROR)" "$WORK/geojson.txt" >&2; fail "GeoJSON: not 3D line strings"; }
grep -q "^Feature Count: 40$" "$WORK/geojson.txt" || { grep -E "^(Layer name|Feature Count|Geometry|ERROR)" "$WORK/geojson.txt" >&2; fail "GeoJSON: expected 40 features"; }
ogrinfo -ro -al -q -where "class = 'crosswalk'" "$WORK/edges.geojson" > "$WORK/crosswalks.txt"
[ "$(grep -c "LINESTRING Z" "$WORK/crosswalks.txt")" = 8 ] || { grep -E "^(Layer name|Feature Count|Geometry|ERROR)" "$WORK/crosswalks.txt" >&2; fail "GeoJSON: expected 8 crosswalks"; }
grep -q "LINESTRING Z (9.5[0-9]* 47.1[0-9]* 450" "$WORK/crosswalks.txt" || fail "GeoJSON: heights near 450 m missing"
echo "ogr client: MVT layers and GeoJSON features as expected"
