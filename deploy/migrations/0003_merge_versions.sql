-- semedge schema, version 3: merge versions of a tile, beside its published map version.
--
-- Each completed merge of a tile writes its aligned poses under tile_version = the tile's
-- new merge_version and removes the older ones, in the transaction that completes the merge
-- job; the reconstruct worker reads the poses of the newest merge_version
-- (services/merge/tile_store.h).
ALTER TABLE tiles ADD COLUMN merge_version bigint NOT NULL DEFAULT 0;
-- Figures of the newest merge (keyframes, sessions, loop closures tried and accepted, between
-- sessions and in all, seconds), for operators and the evaluation.
ALTER TABLE tiles ADD COLUMN merge_stats jsonb;

COMMENT ON COLUMN aligned_poses.tile_version IS
  'merge_version of the tile that wrote the pose';
COMMENT ON COLUMN aligned_poses.position IS
  'the vehicle origin in WGS84: longitude, latitude, height above the ellipsoid';
COMMENT ON COLUMN aligned_poses.qw IS
  'qw, qx, qy, qz: enu_from_vehicle against the east-north-up frame tangent at position';
