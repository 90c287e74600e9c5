#!/bin/sh
# One-shot `roles` service of deploy/docker-compose.yml: once the migration has made the
# schema, creates the services' login roles (passwords from their secret files, set again on
# every run, so a changed file takes effect) and grants each its tables (roles.sql).
#
#   semedge-roles            (as user postgres in the semedge-postgis image)
#
# Environment: PGHOST (default postgis), PGDATABASE (default semedge), SEMEDGE_SECRETS_DIR
# (default /run/secrets: db_password of the superuser, db_password_<service> of each role).
set -eu

log() { echo "semedge-roles: $*" >&2; }

SECRETS="${SEMEDGE_SECRETS_DIR:-/run/secrets}"
export PGHOST="${PGHOST:-postgis}" PGPORT="${PGPORT:-5432}" PGDATABASE="${PGDATABASE:-semedge}" PGUSER=postgres
for s in db_password db_password_ingest db_password_merge db_password_reconstruct db_password_tiles; do
  [ -r "$SECRETS/$s" ] || { log "error: cannot read $SECRETS/$s"; exit 1; }
done
PGPASSWORD="$(cat "$SECRETS/db_password")"
export PGPASSWORD

# The migration runs first (depends_on), but it may have raced a restart of the database.
tries=0
until psql -X -q -tAc "SELECT 1 FROM schema_migrations LIMIT 1" >/dev/null 2>&1; do
  tries=$((tries + 1))
  [ "$tries" -lt 60 ] || { log "error: no schema in $PGDATABASE on $PGHOST after 60 s"; exit 1; }
  sleep 1
done

psql -X -q -v ON_ERROR_STOP=1 -v secrets_dir="$SECRETS" -f /usr/local/share/semedge/roles.sql
log "roles of ingest, merge, reconstruct and tiles granted on $PGDATABASE"
