// The map viewer served at "/": Leaflet (Debian's libjs-leaflet, served locally under
// /leaflet/) drawing the GeoJSON of the visible area, classes coloured, and optionally the
// vector tiles themselves (decoded in the page, drawn on canvas tiles).
//
// Query parameters: lat, lon, z (initial view; default: TileJSON's centre), geojson=0 (hide
// the area layer), mvt=1 (show the vector-tile layer).

#include "services/tiles/tiles_http.h"

namespace semedge::tiles {

const std::string& ViewerPage() {
  static const std::string* page = new std::string(R"html(<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>semedge map</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="stylesheet" href="/leaflet/leaflet.css">
<script src="/leaflet/leaflet.js"></script>
<style>
  html, body, #map { margin: 0; height: 100%; background: #1e1e1e; }
  .leaflet-container { background: #1e1e1e; }
  #legend { position: absolute; right: 8px; bottom: 20px; z-index: 1000; background: rgba(255,255,255,0.85);
            padding: 6px 8px; font: 12px sans-serif; border-radius: 4px; }
  #legend span { display: inline-block; width: 14px; height: 4px; margin-right: 5px; vertical-align: middle; }
</style>
</head>
<body>
<div id="map"></div>
<div id="legend"></div>
<script>
"use strict";
const COLORS = {lane_marking: "#e6194b", drivable_area: "#3cb44b", crosswalk: "#4363d8",
                stop_line: "#f58231", arrow: "#911eb4"};
const params = new URLSearchParams(location.search);
const legend = document.getElementById("legend");
for (const [name, color] of Object.entries(COLORS)) {
  legend.insertAdjacentHTML("beforeend", `<div><span style="background:${color}"></span>${name}</div>`);
}
const map = L.map("map", {maxZoom: 24});
const edges = L.geoJSON(null, {
  style: f => ({color: COLORS[f.properties.class] || "#ffffff", weight: 3, opacity: 0.9, fillOpacity: 0.15}),
  onEachFeature: (f, layer) => layer.bindPopup(
      `${f.properties.class} / ${f.properties.type}<br>edge ${f.properties.edge_id}, v${f.properties.tile_version}` +
      `<br>confidence ${f.properties.confidence.toFixed(2)}, height ${f.properties.height_m} m`)
});
let pending = null;
async function loadEdges() {
  const b = map.getBounds();
  const bbox = [b.getWest(), b.getSouth(), b.getEast(), b.getNorth()]
      .map((v, i) => Math.max(i % 2 ? -90 : -180, Math.min(i % 2 ? 90 : 180, v)).toFixed(7)).join(",");
  if (pending) pending.abort();
  pending = new AbortController();
  try {
    const res = await fetch(`/edges.geojson?bbox=${bbox}&limit=10000`, {signal: pending.signal});
    if (!res.ok) return;
    const data = await res.json();
    edges.clearLayers();
    edges.addData(data);
    document.title = `semedge map (${data.features.length} edges)`;
  } catch (e) { /* aborted by a newer view */ }
}

// Minimal Mapbox Vector Tile decoding: layers, features and geometry commands.
function decodeMvt(bytes) {
  let pos = 0;
  const varint = () => { let v = 0, shift = 0, b;
    do { b = bytes[pos++]; v += (b & 0x7f) * Math.pow(2, shift); shift += 7; } while (b & 0x80); return v; };
  const message = (end, onField) => { while (pos < end) { const key = varint(); onField(key >> 3, key & 7); } };
  const skip = wire => { if (wire === 0) varint(); else if (wire === 2) { const n = varint(); pos += n; }
                         else if (wire === 5) pos += 4; else if (wire === 1) pos += 8; };
  const layers = [];
  message(bytes.length, (field, wire) => {
    if (field !== 3 || wire !== 2) return skip(wire);
    const length = varint(), end = pos + length;
    const layer = {name: "", extent: 4096, features: []};
    message(end, (f, w) => {
      if (f === 1) { const n = varint(); layer.name = new TextDecoder().decode(bytes.subarray(pos, pos + n)); pos += n; }
      else if (f === 5) layer.extent = varint();
      else if (f === 2) {
        const flength = varint(), fend = pos + flength, feature = {type: 0, geometry: []};
        message(fend, (ff, ww) => {
          if (ff === 3) feature.type = varint();
          else if (ff === 4) { const glength = varint(), gend = pos + glength; while (pos < gend) feature.geometry.push(varint()); }
          else skip(ww);
        });
        layer.features.push(feature);
      } else skip(w);
    });
    layers.push(layer);
  });
  return layers;
}
function drawFeature(ctx, geometry, scale, polygon) {
  let x = 0, y = 0, i = 0;
  const zigzag = n => (n >>> 1) ^ -(n & 1);
  ctx.beginPath();
  while (i < geometry.length) {
    const command = geometry[i] & 7, count = geometry[i] >>> 3; i++;
    if (command === 7) { ctx.closePath(); continue; }
    for (let k = 0; k < count; k++) {
      x += zigzag(geometry[i++]); y += zigzag(geometry[i++]);
      if (command === 1) ctx.moveTo(x * scale, y * scale); else ctx.lineTo(x * scale, y * scale);
    }
  }
  if (polygon) ctx.fill();
  ctx.stroke();
}
const VectorTiles = L.GridLayer.extend({
  createTile(coords, done) {
    const canvas = document.createElement("canvas");
    const size = this.getTileSize();
    canvas.width = size.x; canvas.height = size.y;
    fetch(`/tiles/${coords.z}/${coords.x}/${coords.y}.mvt`).then(r => r.arrayBuffer()).then(buffer => {
      const ctx = canvas.getContext("2d");
      ctx.lineWidth = 2;
      for (const layer of decodeMvt(new Uint8Array(buffer))) {
        ctx.strokeStyle = COLORS[layer.name] || "#ffffff";
        ctx.fillStyle = ctx.strokeStyle + "33";
        for (const feature of layer.features) drawFeature(ctx, feature.geometry, size.x / layer.extent, feature.type === 3);
      }
      done(null, canvas);
    }).catch(e => done(e, canvas));
    return canvas;
  }
});
const tiles = new VectorTiles({minZoom: 0, maxZoom: 24});

async function start() {
  let lat = parseFloat(params.get("lat")), lon = parseFloat(params.get("lon")), z = parseFloat(params.get("z"));
  if (isNaN(lat) || isNaN(lon)) {
    const tilejson = await (await fetch("/tiles.json")).json();
    [lon, lat] = tilejson.center;
    if (isNaN(z)) z = tilejson.center[2];
  }
  map.setView([lat, lon], isNaN(z) ? 16 : z);
  const overlays = {"edges (GeoJSON, 3D)": edges, "vector tiles (MVT)": tiles};
  L.control.layers(null, overlays, {collapsed: false}).addTo(map);
  if (params.get("mvt") === "1") tiles.addTo(map);
  if (params.get("geojson") !== "0") {
    edges.addTo(map);
    map.on("moveend", loadEdges);
    loadEdges();
  }
}
start();
</script>
</body>
</html>
)html");
  return *page;
}

}  // namespace semedge::tiles
