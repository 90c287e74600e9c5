-- The services' database roles of deploy/docker-compose.yml, each allowed what its program
-- does and no more; run by roles.sh (as the superuser, after the one-shot migration) on every
-- `up`, so it is idempotent and a new table only needs a line here.
--   semedge               owner of the schema: the one-shot migration (semedge-ingest --migrate_only)
--   semedge_ingest        stores submaps, registers their tiles and queues merge jobs
--   semedge_merge         reads submaps, writes aligned poses, merge versions and jobs
--   semedge_reconstruct   reads submaps and poses, writes edges, tile versions and jobs
--   semedge_tiles         reads the published map
-- psql variable secrets_dir: the directory of the db_password_<service> files (read here,
-- so no password is on a command line).
\set ON_ERROR_STOP on
\set ingest_password `cat :'secrets_dir'/db_password_ingest`
\set merge_password `cat :'secrets_dir'/db_password_merge`
\set reconstruct_password `cat :'secrets_dir'/db_password_reconstruct`
\set tiles_password `cat :'secrets_dir'/db_password_tiles`

SELECT format('CREATE ROLE %I LOGIN', r)
FROM unnest(ARRAY['semedge_ingest', 'semedge_merge', 'semedge_reconstruct', 'semedge_tiles']) AS r
WHERE NOT EXISTS (SELECT 1 FROM pg_roles WHERE rolname = r)
\gexec

ALTER ROLE semedge_ingest LOGIN NOSUPERUSER NOCREATEDB NOCREATEROLE PASSWORD :'ingest_password';
ALTER ROLE semedge_merge LOGIN NOSUPERUSER NOCREATEDB NOCREATEROLE PASSWORD :'merge_password';
ALTER ROLE semedge_reconstruct LOGIN NOSUPERUSER NOCREATEDB NOCREATEROLE PASSWORD :'reconstruct_password';
ALTER ROLE semedge_tiles LOGIN NOSUPERUSER NOCREATEDB NOCREATEROLE PASSWORD :'tiles_password';

BEGIN;
-- Only the owner changes the schema; PUBLIC keeps no CREATE (PostgreSQL 15's default).
REVOKE CREATE ON SCHEMA public FROM PUBLIC;
REVOKE ALL ON ALL TABLES IN SCHEMA public
  FROM semedge_ingest, semedge_merge, semedge_reconstruct, semedge_tiles;
REVOKE ALL ON ALL SEQUENCES IN SCHEMA public
  FROM semedge_ingest, semedge_merge, semedge_reconstruct, semedge_tiles;
GRANT USAGE ON SCHEMA public TO semedge_ingest, semedge_merge, semedge_reconstruct, semedge_tiles;
-- Every program checks the schema version at start-up (common/db/migrations.cc).
GRANT SELECT ON schema_migrations TO semedge_ingest, semedge_merge, semedge_reconstruct, semedge_tiles;

-- services/ingest/ingest_core.cc
GRANT SELECT, INSERT ON submaps, submap_tiles TO semedge_ingest;
GRANT SELECT, INSERT, UPDATE ON tiles TO semedge_ingest;
GRANT SELECT, INSERT ON jobs TO semedge_ingest;
GRANT USAGE ON SEQUENCE jobs_job_id_seq TO semedge_ingest;

-- services/merge/tile_store.cc and common/jobs/job_queue.cc
GRANT SELECT ON submaps, submap_tiles TO semedge_merge;
GRANT SELECT, UPDATE ON tiles TO semedge_merge;
GRANT SELECT, INSERT, DELETE ON aligned_poses TO semedge_merge;
GRANT SELECT, INSERT, UPDATE ON jobs TO semedge_merge;
GRANT USAGE ON SEQUENCE jobs_job_id_seq TO semedge_merge;

-- services/reconstruct/tile_reconstructor.cc, tile_publisher.cc and common/jobs/job_queue.cc
GRANT SELECT ON submaps, submap_tiles, aligned_poses TO semedge_reconstruct;
GRANT SELECT, UPDATE ON tiles TO semedge_reconstruct;
GRANT SELECT, INSERT, DELETE ON edges TO semedge_reconstruct;
GRANT SELECT, INSERT, UPDATE ON jobs TO semedge_reconstruct;
GRANT USAGE ON SEQUENCE jobs_job_id_seq, edges_edge_id_seq TO semedge_reconstruct;

-- services/tiles/tiles_core.cc
GRANT SELECT ON tiles, edges TO semedge_tiles;
COMMIT;
