-- semedge schema, version 2: leases that keep two workers off one tile, and retry backoff.
--
-- At most one running job per kind and tile. A running job holds its tile, also while its
-- lease has expired and it waits to be taken again; a newer pending job of the tile waits
-- behind it (common/jobs/job_queue.h). The index also serves the claim's "is this tile
-- held?" lookup.
CREATE UNIQUE INDEX jobs_one_running ON jobs (kind, z, x, y) WHERE state = 'running';

-- A pending job is not claimed before this time (the backoff after a failed attempt); NULL:
-- at once.
ALTER TABLE jobs ADD COLUMN not_before timestamptz;
