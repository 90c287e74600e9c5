#!/usr/bin/env python3
"""The compose tests' view of the map: fetches and compares GeoJSON from semedge-tiles.

  geojson.py fetch URL BBOX OUT     all edges of BBOX (/edges.geojson, every page) into OUT
  geojson.py count FILE             number of edges
  geojson.py compare A B [--tol_deg 1e-9] [--tol_m 0.001] [--tol_confidence 1e-9]
                                    exit 0 when both maps hold the same edges: same class,
                                    type, counts, vertices and confidences (within the
                                    tolerances; the defaults are the GeoJSON's printed
                                    precision); edge ids and publication order do not matter
"""

import json
import sys
import urllib.parse
import urllib.request


def fetch(url, bbox, out):
    features = []
    token = ""
    while True:
        query = {"bbox": bbox, "limit": "10000"}
        if token:
            query["page_token"] = token
        with urllib.request.urlopen(f"{url}/edges.geojson?{urllib.parse.urlencode(query)}", timeout=60) as r:
            page = json.load(r)
        features.extend(page["features"])
        token = page.get("next_page_token", "")
        if not token:
            break
    with open(out, "w") as f:
        json.dump({"type": "FeatureCollection", "features": features}, f)


def load(path):
    with open(path) as f:
        return json.load(f)["features"]


def vertices(feature):
    coords = feature["geometry"]["coordinates"]
    return coords[0] if feature["geometry"]["type"] == "Polygon" else coords


def key(feature):
    p = feature["properties"]
    v = vertices(feature)
    return (p["class"], p["type"], p["closed"], p["observation_count"], p["session_count"], len(v),
            tuple(round(c, 6) for c in v[0][:2]), tuple(round(c, 6) for c in v[-1][:2]))


def compare(a_path, b_path, tol_deg, tol_m, tol_confidence):
    a = sorted(load(a_path), key=key)
    b = sorted(load(b_path), key=key)
    print(f"{a_path}: {len(a)} edges; {b_path}: {len(b)} edges")
    if len(a) != len(b):
        print("FAIL: edge counts differ")
        return 1
    max_deg = max_m = max_confidence = 0.0
    mismatches = 0
    for fa, fb in zip(a, b):
        pa, pb = fa["properties"], fb["properties"]
        va, vb = vertices(fa), vertices(fb)
        confidence_difference = abs(pa["confidence"] - pb["confidence"])
        max_confidence = max(max_confidence, confidence_difference)
        same = (key(fa)[:6] == key(fb)[:6] and confidence_difference <= tol_confidence and
                abs(pa["height_m"] - pb["height_m"]) <= tol_m)
        for ca, cb in zip(va, vb):
            max_deg = max(max_deg, abs(ca[0] - cb[0]), abs(ca[1] - cb[1]))
            max_m = max(max_m, abs(ca[2] - cb[2]))
            if abs(ca[0] - cb[0]) > tol_deg or abs(ca[1] - cb[1]) > tol_deg or abs(ca[2] - cb[2]) > tol_m:
                same = False
        if not same:
            mismatches += 1
            if mismatches <= 3:
                print(f"differs: {pa['class']}/{pa['type']} edge {pa['edge_id']} vs {pb['edge_id']}")
    print(f"largest vertex difference: {max_deg:.2e} deg, {max_m:.3f} m; largest confidence difference "
          f"{max_confidence:.1e}; {mismatches} edges differ")
    return 0 if mismatches == 0 else 1


def main(argv):
    if len(argv) == 5 and argv[1] == "fetch":
        fetch(argv[2], argv[3], argv[4])
        return 0
    if len(argv) == 3 and argv[1] == "count":
        print(len(load(argv[2])))
        return 0
    if len(argv) >= 4 and argv[1] == "compare":
        tolerances = {"--tol_deg": 1e-9, "--tol_m": 0.001, "--tol_confidence": 1e-9}
        rest = argv[4:]
        while rest:
            if rest[0] not in tolerances or len(rest) < 2:
                print(f"compare: unknown option or missing value: {' '.join(rest)}", file=sys.stderr)
                return 2
            tolerances[rest[0]] = float(rest[1])
            rest = rest[2:]
        return compare(argv[2], argv[3], tolerances["--tol_deg"], tolerances["--tol_m"],
                       tolerances["--tol_confidence"])
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv))
