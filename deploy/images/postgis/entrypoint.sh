#!/bin/sh
# Starts PostgreSQL in the data volume, creating the cluster on first start:
#   - superuser postgres and role POSTGRES_USER (default semedge) with the password from
#     POSTGRES_PASSWORD_FILE or POSTGRES_PASSWORD (required on first start, ignored later),
#   - database POSTGRES_DB (default semedge) owned by that role, with the postgis extension,
#   - then *.sql and *.sh from /docker-entrypoint-initdb.d, in name order,
#   - network logins by password (scram-sha-256); the socket inside the container trusts.
# Runs the server as postgres: as root it prepares the directories and drops to that user.
set -eu

log() { echo "postgis-entrypoint: $*" >&2; }
die() { log "error: $*"; exit 1; }

PGDATA="${PGDATA:-/var/lib/postgresql/data}"
POSTGRES_DB="${POSTGRES_DB:-semedge}"
POSTGRES_USER="${POSTGRES_USER:-semedge}"
export PGDATA
MARKER="$PGDATA/.semedge-initialised"

case "${1:-}" in
  '') set -- postgres ;;
  -*) set -- postgres "$@" ;;
esac

if [ "$1" = postgres ] && [ "$(id -u)" = 0 ]; then
  mkdir -p "$PGDATA" /run/postgresql
  chown postgres:postgres /run/postgresql
  [ "$(stat -c %U "$PGDATA")" = postgres ] || chown -R postgres:postgres "$PGDATA"
  chmod 700 "$PGDATA"
  # A secret file may be readable by root only; hand the server user a private copy.
  if [ ! -f "$MARKER" ] && [ -n "${POSTGRES_PASSWORD_FILE:-}" ]; then
    [ -r "$POSTGRES_PASSWORD_FILE" ] || die "cannot read POSTGRES_PASSWORD_FILE=$POSTGRES_PASSWORD_FILE"
    install -o postgres -g postgres -m 600 "$POSTGRES_PASSWORD_FILE" /run/postgresql/.password
    POSTGRES_PASSWORD_FILE=/run/postgresql/.password
    export POSTGRES_PASSWORD_FILE
  fi
  exec setpriv --reuid=postgres --regid=postgres --init-groups "$0" "$@"
fi

if [ "$1" != postgres ]; then
  exec "$@"
fi

if [ -s "$PGDATA/PG_VERSION" ] && [ ! -f "$MARKER" ]; then
  die "$PGDATA holds a cluster whose first start did not finish; remove the volume and start again"
fi

if [ ! -s "$PGDATA/PG_VERSION" ]; then
  if [ -n "${POSTGRES_PASSWORD_FILE:-}" ]; then
    password="$(cat "$POSTGRES_PASSWORD_FILE")"
  else
    password="${POSTGRES_PASSWORD:-}"
  fi
  [ -n "$password" ] || die "first start needs POSTGRES_PASSWORD_FILE or POSTGRES_PASSWORD"
  rm -f /run/postgresql/.password

  log "initialising a cluster in $PGDATA"
  pwfile="$(mktemp)"
  printf '%s\n' "$password" >"$pwfile"
  initdb --username=postgres --pwfile="$pwfile" --encoding=UTF8 --locale=C.UTF-8 \
    --auth-local=trust --auth-host=scram-sha-256 >/dev/null
  rm -f "$pwfile"
  cat >>"$PGDATA/postgresql.conf" <<'CONF'

# semedge container settings
listen_addresses = '*'
port = 5432
unix_socket_directories = '/run/postgresql'
password_encryption = scram-sha-256
log_line_prefix = '%m [%p] %q%u@%d '
# A client gone without a word (a partition, a host lost) is noticed within about half a
# minute, its session ended and its locks released; the kernel alone would wait two hours.
tcp_keepalives_idle = 10
tcp_keepalives_interval = 5
tcp_keepalives_count = 3
tcp_user_timeout = 20s
CONF
  cat >>"$PGDATA/pg_hba.conf" <<'HBA'

# semedge: password logins from the container network
host    all             all             all                     scram-sha-256
HBA

  # Socket only while initialising, so the TCP healthcheck stays red until the end.
  pg_ctl -D "$PGDATA" -o "-c listen_addresses=''" -w -t 60 start >/dev/null
  psql_init() { psql -X -q -v ON_ERROR_STOP=1 -h /run/postgresql -U postgres "$@"; }
  {
    if [ "$POSTGRES_USER" != postgres ]; then
      printf '%s\n' "CREATE ROLE \"$POSTGRES_USER\" LOGIN PASSWORD :'password';"
    fi
    printf '%s\n' "CREATE DATABASE \"$POSTGRES_DB\" OWNER \"$POSTGRES_USER\";"
    printf '\\connect "%s"\n' "$POSTGRES_DB"
    printf '%s\n' "CREATE EXTENSION IF NOT EXISTS postgis;"
  } | psql_init -d postgres -v password="$password"
  unset password

  for f in /docker-entrypoint-initdb.d/*; do
    [ -e "$f" ] || continue
    case "$f" in
      *.sql) log "running $f"; psql_init -d "$POSTGRES_DB" -f "$f" ;;
      *.sh) log "running $f"; POSTGRES_DB="$POSTGRES_DB" POSTGRES_USER="$POSTGRES_USER" sh "$f" ;;
      *) log "ignoring $f" ;;
    esac
  done

  postgis_version="$(psql_init -d "$POSTGRES_DB" -tAc 'SELECT postgis_lib_version()')"
  pg_ctl -D "$PGDATA" -m fast -w -t 60 stop >/dev/null
  touch "$MARKER"
  log "cluster ready: database $POSTGRES_DB, owner $POSTGRES_USER, postgis $postgis_version"
fi

rm -f /run/postgresql/.password
exec "$@"
