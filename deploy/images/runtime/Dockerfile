# Runtime of semedge's C++ programs (semedge-ingest, semedge-upload, ...).
# The programs are built on the host; scripts/images.sh stages a small context:
#   bin/           the programs (stripped)
#   lib/           shared libraries that no Debian package provides (usually empty)
#   packages.txt   the Debian packages owning the programs' shared libraries, found with
#                  ldd + dpkg -S on the host at build time (plus packages.base.txt), so a new
#                  link dependency needs no edit here; the host's own Debian 12 packages are
#                  the ones the programs were linked against, so the names map one to one.
#   entrypoint.sh
#   healthcheck.sh  semedge-healthcheck: HTTP and worker checks for the compose health checks
# BASE_IMAGE is debian:bookworm-slim, or a local copy with packages.txt preinstalled where
# build steps have no network.
ARG BASE_IMAGE=debian:bookworm-slim
FROM ${BASE_IMAGE}

COPY packages.txt /usr/share/semedge/runtime-packages.txt
RUN set -eu; \
    missing=''; \
    for p in $(grep -v '^[[:space:]]*#' /usr/share/semedge/runtime-packages.txt); do \
      dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing="$missing $p"; \
    done; \
    if [ -n "$missing" ]; then \
      apt-get update; \
      DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $missing; \
      rm -rf /var/lib/apt/lists/*; \
    fi; \
    echo 'semedge:x:10001:10001:semedge:/nonexistent:/usr/sbin/nologin' >> /etc/passwd; \
    echo 'semedge:x:10001:' >> /etc/group; \
    echo 'semedge:!:19000::::::' >> /etc/shadow

COPY lib/ /usr/local/lib/semedge/
RUN echo /usr/local/lib/semedge > /etc/ld.so.conf.d/semedge.conf && ldconfig
COPY entrypoint.sh /usr/local/bin/semedge-entrypoint
COPY healthcheck.sh /usr/local/bin/semedge-healthcheck
COPY bin/ /usr/local/bin/

USER semedge
WORKDIR /tmp
ENTRYPOINT ["/usr/bin/tini", "--", "semedge-entrypoint"]
