-- semedge schema, version 4: the edges in Web Mercator beside their 3D geometry, for the tile
-- server.
--
-- Vector tiles are cut in EPSG:3857: transforming every vertex of every edge that a tile
-- touches, on every uncached request, was the larger part of a tile query. The stored 2D
-- projection is computed once, when the edge is published, and has its own GiST index.
ALTER TABLE edges ADD COLUMN geom_3857 geometry(Geometry, 3857)
  GENERATED ALWAYS AS (ST_Transform(ST_Force2D(geom), 3857)) STORED;
CREATE INDEX edges_geom_3857_gist ON edges USING gist (geom_3857);

COMMENT ON COLUMN edges.geom_3857 IS
  'geom without heights in Web Mercator (EPSG:3857), as vector tiles are cut';
