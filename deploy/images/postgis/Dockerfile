# PostgreSQL 15 with PostGIS 3 from Debian's packages.
# Built by scripts/images.sh; BASE_IMAGE is debian:bookworm-slim, or a local copy of it with
# packages.txt already installed where build steps have no network.
ARG BASE_IMAGE=debian:bookworm-slim
FROM ${BASE_IMAGE}

COPY packages.txt /usr/share/semedge/postgis-packages.txt
# Installs only what the base lacks; the distribution's default cluster is not wanted (the
# entrypoint makes one in the data volume).
RUN set -eu; \
    mkdir -p /etc/postgresql-common; \
    echo 'create_main_cluster = false' > /etc/postgresql-common/createcluster.conf; \
    missing=''; \
    for p in $(grep -v '^[[:space:]]*#' /usr/share/semedge/postgis-packages.txt); do \
      dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing="$missing $p"; \
    done; \
    if [ -n "$missing" ]; then \
      apt-get update; \
      DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $missing; \
      rm -rf /var/lib/apt/lists/*; \
    fi; \
    rm -rf /var/lib/postgresql/15/main /etc/postgresql/15/main; \
    mkdir -p /var/lib/postgresql/data /run/postgresql /docker-entrypoint-initdb.d; \
    chown postgres:postgres /var/lib/postgresql /var/lib/postgresql/data /run/postgresql; \
    chmod 700 /var/lib/postgresql/data; \
    chmod 2775 /run/postgresql

ENV PATH=/usr/lib/postgresql/15/bin:$PATH \
    PGDATA=/var/lib/postgresql/data \
    LANG=C.UTF-8

COPY entrypoint.sh /usr/local/bin/semedge-postgis-entrypoint
# The one-shot `roles` service of deploy/docker-compose.yml.
COPY roles.sh /usr/local/bin/semedge-roles
COPY roles.sql /usr/local/share/semedge/roles.sql
VOLUME /var/lib/postgresql/data
EXPOSE 5432
# SIGINT is PostgreSQL's fast shutdown: open sessions are ended instead of awaited.
STOPSIGNAL SIGINT
# Over TCP, so it turns healthy only once the final server (not the init one) listens.
HEALTHCHECK --interval=5s --timeout=5s --start-period=60s --retries=5 \
  CMD pg_isready -q -h 127.0.0.1 -p 5432 -U postgres -d "${POSTGRES_DB:-semedge}" || exit 1
ENTRYPOINT ["semedge-postgis-entrypoint"]
CMD ["postgres"]
