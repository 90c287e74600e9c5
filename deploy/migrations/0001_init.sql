-- semedge schema, version 1: submaps and their footprints, processing tiles, the job queue,
-- aligned poses and reconstructed edges. Geometries are WGS84 (SRID 4326).

CREATE EXTENSION IF NOT EXISTS postgis;

-- One row per uploaded submap; the compressed blob is kept as uploaded.
CREATE TABLE submaps (
  submap_id       text PRIMARY KEY,
  vehicle_id      text NOT NULL,
  session_id      text NOT NULL,
  sequence        integer NOT NULL CHECK (sequence >= 0),
  format_version  integer NOT NULL,
  content_sha256  text NOT NULL CHECK (content_sha256 ~ '^[0-9a-f]{64}$'),
  -- Already zstd-compressed: stored out of line without a second compression.
  blob            bytea NOT NULL,
  blob_bytes      integer NOT NULL,
  keyframe_count  integer NOT NULL,
  landmark_count  integer NOT NULL,
  contour_count   integer NOT NULL,
  length_m        double precision NOT NULL,
  -- Area the submap's camera can have seen: the keyframe track buffered by the view range.
  footprint       geometry(Polygon, 4326) NOT NULL,
  -- Keyframe positions by the submap's own (GPS-anchored) poses, heights above the ellipsoid.
  track           geometry(LineStringZ, 4326) NOT NULL,
  captured_at     timestamptz NOT NULL,
  received_at     timestamptz NOT NULL DEFAULT now()
);
ALTER TABLE submaps ALTER COLUMN blob SET STORAGE EXTERNAL;
CREATE INDEX submaps_footprint_gist ON submaps USING gist (footprint);
CREATE INDEX submaps_session ON submaps (session_id, sequence);
CREATE INDEX submaps_vehicle ON submaps (vehicle_id);

-- Processing tiles (web-mercator tiles of one fixed zoom, common/geo/tile_math.h).
CREATE TABLE tiles (
  z               integer NOT NULL,
  x               integer NOT NULL,
  y               integer NOT NULL,
  bounds          geometry(Polygon, 4326) NOT NULL,
  -- Newest published map version of the tile (0: nothing published yet).
  version         bigint NOT NULL DEFAULT 0,
  -- Submaps that touch the tile, and when the last one arrived.
  input_count     bigint NOT NULL DEFAULT 0,
  last_input_at   timestamptz,
  merged_at       timestamptz,
  published_at    timestamptz,
  PRIMARY KEY (z, x, y)
);
CREATE INDEX tiles_bounds_gist ON tiles USING gist (bounds);

-- Which submaps touch which tile.
CREATE TABLE submap_tiles (
  submap_id       text NOT NULL REFERENCES submaps (submap_id) ON DELETE CASCADE,
  z               integer NOT NULL,
  x               integer NOT NULL,
  y               integer NOT NULL,
  PRIMARY KEY (z, x, y, submap_id),
  FOREIGN KEY (z, x, y) REFERENCES tiles (z, x, y)
);
CREATE INDEX submap_tiles_submap ON submap_tiles (submap_id);

-- The work queue. A job is claimed with FOR UPDATE SKIP LOCKED and held by a lease that its
-- worker renews; an expired lease makes the job claimable again.
CREATE TABLE jobs (
  job_id          bigserial PRIMARY KEY,
  kind            text NOT NULL CHECK (kind IN ('merge', 'reconstruct')),
  z               integer NOT NULL,
  x               integer NOT NULL,
  y               integer NOT NULL,
  state           text NOT NULL DEFAULT 'pending'
                    CHECK (state IN ('pending', 'running', 'done', 'failed')),
  attempts        integer NOT NULL DEFAULT 0,
  max_attempts    integer NOT NULL DEFAULT 5,
  lease_owner     text,
  lease_expires_at timestamptz,
  last_error      text,
  created_at      timestamptz NOT NULL DEFAULT now(),
  updated_at      timestamptz NOT NULL DEFAULT now(),
  FOREIGN KEY (z, x, y) REFERENCES tiles (z, x, y)
);
-- At most one pending job per kind and tile: later inputs join the waiting job.
CREATE UNIQUE INDEX jobs_one_pending ON jobs (kind, z, x, y) WHERE state = 'pending';
CREATE INDEX jobs_claimable ON jobs (kind, created_at) WHERE state IN ('pending', 'running');

-- Keyframe poses after multi-session merging, per tile version.
CREATE TABLE aligned_poses (
  z               integer NOT NULL,
  x               integer NOT NULL,
  y               integer NOT NULL,
  tile_version    bigint NOT NULL,
  submap_id       text NOT NULL REFERENCES submaps (submap_id) ON DELETE CASCADE,
  keyframe_index  integer NOT NULL,
  -- ENU position of the vehicle in the tile's local frame (origin: tile centre, height 0).
  position        geometry(PointZ, 4326) NOT NULL,
  -- enu_from_vehicle rotation as a unit quaternion.
  qw double precision NOT NULL,
  qx double precision NOT NULL,
  qy double precision NOT NULL,
  qz double precision NOT NULL,
  PRIMARY KEY (z, x, y, tile_version, submap_id, keyframe_index)
);

-- Reconstructed 3D edges, per tile version.
CREATE TABLE edges (
  edge_id           bigserial PRIMARY KEY,
  z                 integer NOT NULL,
  x                 integer NOT NULL,
  y                 integer NOT NULL,
  tile_version      bigint NOT NULL,
  semantic_class    text NOT NULL,
  edge_type         text NOT NULL,
  closed            boolean NOT NULL,
  geom              geometry(GeometryZ, 4326) NOT NULL,
  observation_count integer NOT NULL,
  session_count     integer NOT NULL,
  residual_px       double precision NOT NULL,
  confidence        double precision NOT NULL,
  mean_height_m     double precision NOT NULL
);
CREATE INDEX edges_geom_gist ON edges USING gist (geom);
CREATE INDEX edges_tile ON edges (z, x, y, tile_version);
