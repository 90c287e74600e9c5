#!/usr/bin/env bash
# Headless Chromium opens the viewer at / and screenshots it: edges drawn from the GeoJSON
# (and, in a second shot, from the vector tiles) must show pixels of the class colours.
# Usage: viewer_test.sh BIN_DIR [PROTO_DIR]     Exit 77 (skip) without chromium or Debian's Leaflet.
BIN_DIR=$1
CHROMIUM=$(command -v chromium || command -v chromium-browser || true)
[ -n "$CHROMIUM" ] || { echo "chromium missing: skipped"; exit 77; }
[ -f /usr/share/javascript/leaflet/leaflet.js ] || { echo "libjs-leaflet missing: skipped"; exit 77; }
command -v curl > /dev/null || { echo "curl missing: skipped"; exit 77; }
source "$(dirname "$0")/client_test_env.sh"

shoot() {  # shoot QUERY FILE
  timeout 60 "$CHROMIUM" --headless --no-sandbox --disable-gpu --hide-scrollbars --no-first-run \
    --user-data-dir="$WORK/chromium" --window-size=900,700 --virtual-time-budget=15000 \
    --screenshot="$2" "$TILES_HTTP/?$1" > "$WORK/chromium.log" 2>&1 || true
  [ -s "$2" ] || { tail -20 "$WORK/chromium.log" >&2; fail "no screenshot for ?$1"; }
}
# The map's centre at zoom 17: all four processing tiles in view.
view="lat=47.1374&lon=9.5251&z=17"
shoot "$view" "$WORK/geojson.png"
shoot "$view&geojson=0&mvt=1" "$WORK/mvt.png"

# Counts pixels near each class colour in a PNG (8-bit RGB/RGBA, as Chromium writes them).
/usr/bin/python3 - "$WORK/geojson.png" "$WORK/mvt.png" <<'PY'
import struct, sys, zlib

COLORS = {"lane_marking": (0xe6, 0x19, 0x4b), "drivable_area": (0x3c, 0xb4, 0x4b), "crosswalk": (0x43, 0x63, 0xd8),
          "stop_line": (0xf5, 0x82, 0x31), "arrow": (0x91, 0x1e, 0xb4)}

def read_png(path):
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat = 8, b""
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, color = struct.unpack(">IIBB", body[:10])
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    assert depth == 8 and color in (2, 6), f"unsupported PNG (depth {depth}, colour type {color})"
    channels = 3 if color == 2 else 4
    raw, stride = zlib.decompress(idat), width * channels
    rows, previous, i = [], bytearray(stride), 0
    for _ in range(height):
        kind, line = raw[i], bytearray(raw[i + 1:i + 1 + stride])
        i += 1 + stride
        for x in range(stride):
            a = line[x - channels] if x >= channels else 0
            b = previous[x]
            c = previous[x - channels] if x >= channels else 0
            if kind == 1: line[x] = (line[x] + a) & 255
            elif kind == 2: line[x] = (line[x] + b) & 255
            elif kind == 3: line[x] = (line[x] + (a + b) // 2) & 255
            elif kind == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[x] = (line[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(bytes(line))
        previous = line
    return width, height, channels, rows

failed = False
for path in sys.argv[1:]:
    width, height, channels, rows = read_png(path)
    counts = dict.fromkeys(COLORS, 0)
    for row in rows:
        for x in range(0, width * channels, channels):
            r, g, b = row[x], row[x + 1], row[x + 2]
            for name, (cr, cg, cb) in COLORS.items():
                if abs(r - cr) < 24 and abs(g - cg) < 24 and abs(b - cb) < 24:
                    counts[name] += 1
    print(path.rsplit("/", 1)[-1], width, "x", height, counts)
    # The legend shows every colour too (14x4 px each): the map must add far more.
    for name, count in counts.items():
        if count < 300:
            print(f"FAIL: {path}: only {count} pixels of {name}", file=sys.stderr)
            failed = True
sys.exit(1 if failed else 0)
PY
echo "viewer: edges drawn in the class colours (GeoJSON and MVT)"
