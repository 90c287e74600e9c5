#!/usr/bin/env bash
# Builds semedge's container images without a container registry.
#
#   scripts/images.sh [BUILD_DIR]        (run as root from anywhere; BUILD_DIR defaults to build)
#
# 1. Base: `debian:bookworm-slim`. Where the tag is missing it is made locally with
#    debootstrap (minbase) from the Debian mirror named in the machine's apt configuration
#    and `docker import`ed; a pulled tag (SEMEDGE_BASE_PULL=1 or beforehand) is used as is.
#    The Dockerfiles only ever say `FROM debian:bookworm-slim`.
# 2. Whether a `docker build` step reaches the mirror is probed once per run (bridge network,
#    then host network). If neither does, each image's Debian packages are installed into a
#    copy of the base root with chroot on the host and imported as that image's base, so the
#    Dockerfile's install step finds nothing missing and needs no network.
# 3. Project images: semedge-postgis (deploy/images/postgis) and semedge-runtime
#    (deploy/images/runtime, with the programs from BUILD_DIR/bin, staged into a small context).
# 4. deploy/secrets/*.txt are generated where missing.
#
# Environment:
#   SEMEDGE_IMAGE_TAG        tag of the project images (default dev)
#   SEMEDGE_DEBIAN_MIRROR    mirror URL; default: first apt source serving bookworm
#   SEMEDGE_BUILD_NETWORK    bridge | host | offline: skip the probe
#   SEMEDGE_RUNTIME_BINS     space-separated program paths for the runtime image
#                            (default: BUILD_DIR/bin/semedge-*)
#   SEMEDGE_SKIP_RUNTIME=1   build only the base and PostGIS images
#   SEMEDGE_BASE_PULL=1      pull debian:bookworm-slim from a registry instead of debootstrap
# Idempotent: existing base tags are kept, Docker's layer cache makes reruns quick.
set -euo pipefail

log() { printf 'images: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 1; }

REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD_DIR="${1:-build}"
case "$BUILD_DIR" in /*) ;; *) BUILD_DIR="$PWD/$BUILD_DIR" ;; esac
TAG="${SEMEDGE_IMAGE_TAG:-dev}"
BASE_IMAGE="debian:bookworm-slim"
SUITE="bookworm"
IMAGES_DIR="$REPO_ROOT/deploy/images"
START_S=$SECONDS

[ "$(id -u)" -eq 0 ] || die "needs root (debootstrap, chroot)"
command -v docker >/dev/null || die "docker not found"
docker info >/dev/null 2>&1 || die "no Docker engine answers"

WORK="$(mktemp -d /var/tmp/semedge-images.XXXXXX)"
MOUNTED=()
cleanup() {
  local m
  for m in "${MOUNTED[@]}"; do umount -l "$m" 2>/dev/null || true; done
  rm -rf --one-file-system "$WORK"
}
trap cleanup EXIT

# --- Debian mirror from apt's configuration ----------------------------------------------------

# Prints the first URI that serves SUITE in /etc/apt/sources.list and
# /etc/apt/sources.list.d/*.{list,sources} (one-line and deb822 formats).
apt_uri_for_suite() {
  local suite="$1" f files=()
  [ -f /etc/apt/sources.list ] && files+=(/etc/apt/sources.list)
  for f in /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources; do
    [ -f "$f" ] && files+=("$f")
  done
  [ ${#files[@]} -gt 0 ] || return 1
  local f2
  for f2 in "${files[@]}"; do
    case "$f2" in
      *.sources)
        awk -v want="$suite" '
          function flush() {
            if (types ~ /(^| )deb( |$)/ && enabled != "no") {
              n = split(suites, s, " ")
              for (i = 1; i <= n; i++) if (s[i] == want) { split(uris, u, " "); if (u[1] != "") { print u[1]; found = 1; exit } }
            }
            types = ""; uris = ""; suites = ""; enabled = ""; last = ""
          }
          /^[ \t]*#/ { next }
          /^[ \t]*$/ { flush(); next }
          /^[ \t]/ { if (last == "uris") uris = uris " " $0; else if (last == "suites") suites = suites " " $0; next }
          {
            key = tolower($0); sub(/:.*/, "", key)
            val = $0; sub(/^[^:]*:[ \t]*/, "", val); gsub(/\t/, " ", val)
            last = key
            if (key == "types") types = val
            else if (key == "uris") uris = val
            else if (key == "suites") suites = val
            else if (key == "enabled") enabled = tolower(val)
          }
          END { if (!found) flush() }' "$f2" | head -n1
        ;;
      *)
        awk -v want="$suite" '
          /^[ \t]*#/ { next }
          $1 == "deb" {
            i = 2
            if ($i ~ /^\[/) { while (i <= NF && $i !~ /\]$/) i++; i++ }
            if ($(i + 1) == want) { print $i; exit }
          }' "$f2" | head -n1
        ;;
    esac
  done | head -n1
}

MIRROR="${SEMEDGE_DEBIAN_MIRROR:-$(apt_uri_for_suite "$SUITE" || true)}"
[ -n "$MIRROR" ] || die "no apt source serves suite $SUITE (set SEMEDGE_DEBIAN_MIRROR)"
SECURITY_MIRROR="$(apt_uri_for_suite "$SUITE-security" || true)"
UPDATES_MIRROR="$(apt_uri_for_suite "$SUITE-updates" || true)"

# --- base image ----------------------------------------------------------------------------------

image_exists() { docker image inspect "$1" >/dev/null 2>&1; }

mount_chroot() {
  local root="$1"
  mount -t proc proc "$root/proc"; MOUNTED=("$root/proc" "${MOUNTED[@]}")
  cp /etc/resolv.conf "$root/etc/resolv.conf"
  printf '#!/bin/sh\nexit 101\n' >"$root/usr/sbin/policy-rc.d"
  chmod 755 "$root/usr/sbin/policy-rc.d"
}

umount_chroot() {
  local root="$1"
  umount "$root/proc"
  MOUNTED=("${MOUNTED[@]/$root\/proc/}")
  rm -f "$root/usr/sbin/policy-rc.d"
  : >"$root/etc/resolv.conf"
}

# Leaves only what an image needs: no package lists, caches, logs or host files.
trim_root() {
  local root="$1"
  rm -rf "$root"/var/lib/apt/lists/* "$root"/var/cache/apt/*.bin \
    "$root"/var/cache/apt/archives/*.deb "$root"/var/cache/apt/archives/partial/* \
    "$root"/var/cache/debconf/*-old "$root"/var/lib/dpkg/*-old \
    "$root"/var/log/apt/* "$root"/var/log/dpkg.log "$root"/var/log/alternatives.log \
    "$root"/tmp/* "$root"/var/tmp/*
  : >"$root/etc/resolv.conf"
  : >"$root/etc/hostname"
}

build_base() {
  local root="$WORK/base-root" t0=$SECONDS
  log "base: $BASE_IMAGE missing; debootstrap $SUITE from $MIRROR (about a minute)"
  mkdir -p "$root"
  if ! debootstrap --variant=minbase "$SUITE" "$root" "$MIRROR" >"$WORK/debootstrap.log" 2>&1; then
    tail -n 30 "$WORK/debootstrap.log" >&2
    die "debootstrap failed"
  fi
  {
    echo "deb $MIRROR $SUITE main"
    [ -n "$UPDATES_MIRROR" ] && echo "deb $UPDATES_MIRROR $SUITE-updates main"
    [ -n "$SECURITY_MIRROR" ] && echo "deb $SECURITY_MIRROR $SUITE-security main"
  } >"$root/etc/apt/sources.list"
  # As in Debian's slim images: no manuals or translations in containers.
  cat >"$root/etc/dpkg/dpkg.cfg.d/docker-slim" <<'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/groff/*
path-exclude /usr/share/info/*
path-exclude /usr/share/lintian/*
path-exclude /usr/share/linda/*
path-exclude /usr/share/locale/*
path-include /usr/share/locale/locale.alias
EOF
  cat >"$root/etc/apt/apt.conf.d/docker-clean" <<'EOF'
DPkg::Post-Invoke { "rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true"; };
APT::Update::Post-Invoke { "rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true"; };
Dir::Cache::pkgcache "";
Dir::Cache::srcpkgcache "";
EOF
  echo 'Acquire::Languages "none";' >"$root/etc/apt/apt.conf.d/docker-no-languages"
  if [ -n "$SECURITY_MIRROR$UPDATES_MIRROR" ]; then
    mount_chroot "$root"
    log "base: applying $SUITE-updates/-security"
    DEBIAN_FRONTEND=noninteractive chroot "$root" sh -c 'apt-get update -qq && apt-get upgrade -y -qq' \
      >"$WORK/upgrade.log" 2>&1 || { tail -n 30 "$WORK/upgrade.log" >&2; die "upgrade in base root failed"; }
    umount_chroot "$root"
  fi
  rm -rf "$root"/usr/share/doc/*/[!c]* "$root"/usr/share/man/* "$root"/usr/share/info/* \
    "$root"/usr/share/locale/[!l]* 2>/dev/null || true
  trim_root "$root"
  tar -C "$root" --numeric-owner -c . |
    docker import -c 'CMD ["bash"]' -m "debootstrap --variant=minbase $SUITE" - "$BASE_IMAGE" >/dev/null
  rm -rf --one-file-system "$root"
  log "base: imported $BASE_IMAGE ($(docker image inspect -f '{{.Size}}' "$BASE_IMAGE" | awk '{printf "%.0f MB", $1/1e6}')) in $((SECONDS - t0)) s"
}

if image_exists "$BASE_IMAGE"; then
  log "base: $BASE_IMAGE present"
elif [ "${SEMEDGE_BASE_PULL:-0}" = 1 ]; then
  log "base: pulling $BASE_IMAGE"
  docker pull -q "$BASE_IMAGE" >/dev/null || die "docker pull $BASE_IMAGE failed"
else
  build_base
fi

# --- can a build step reach the mirror? --------------------------------------------------------

probe_network() {
  local net="$1"
  timeout 90 docker run --rm --network "$net" "$BASE_IMAGE" sh -c \
    'apt-get -qq -o Acquire::Retries=0 -o Acquire::http::Timeout=15 -o Acquire::https::Timeout=15 update 2>&1 | grep -q "^[WE]:" && exit 1; apt-cache show libc6 >/dev/null 2>&1' \
    >/dev/null 2>&1
}

BUILD_NETWORK="${SEMEDGE_BUILD_NETWORK:-}"
if [ -z "$BUILD_NETWORK" ]; then
  if probe_network bridge; then
    BUILD_NETWORK=bridge
  elif probe_network host; then
    BUILD_NETWORK=host
  else
    BUILD_NETWORK=offline
  fi
  log "build steps reach the mirror: $BUILD_NETWORK$( [ "$BUILD_NETWORK" = offline ] && echo ' (no; packages go into the base root on the host)')"
fi
case "$BUILD_NETWORK" in
  bridge) BUILD_NET_ARGS=() ;;
  host) BUILD_NET_ARGS=(--network host) ;;
  offline) BUILD_NET_ARGS=(--network none) ;;
  *) die "SEMEDGE_BUILD_NETWORK must be bridge, host or offline" ;;
esac

# Prints the base image to build NAME on: debian:bookworm-slim where build steps can install
# packages themselves, else a local image with the packages of PKGFILE preinstalled.
base_for() {
  local name="$1" pkgfile="$2"
  if [ "$BUILD_NETWORK" != offline ]; then
    echo "$BASE_IMAGE"
    return
  fi
  local base_id key repo tag root cid
  base_id="$(docker image inspect -f '{{.Id}}' "$BASE_IMAGE")"
  key="$( { echo "$base_id"; grep -v '^[[:space:]]*#' "$pkgfile" | tr -s ' \t' '\n' | sed '/^$/d' | sort -u; } | sha256sum | cut -c1-16)"
  repo="semedge-local/$name-base"
  tag="$repo:$key"
  if image_exists "$tag"; then
    log "$name: preinstalled base $tag present"
    echo "$tag"
    return
  fi
  local pkgs
  pkgs="$(grep -v '^[[:space:]]*#' "$pkgfile" | tr -s ' \t' '\n' | sed '/^$/d' | sort -u | tr '\n' ' ')"
  log "$name: installing into a base root on the host: $pkgs"
  root="$WORK/$name-root"
  mkdir -p "$root"
  cid="$(docker create "$BASE_IMAGE" true)"
  docker export "$cid" | tar -C "$root" --numeric-owner -xp
  docker rm "$cid" >/dev/null
  mount_chroot "$root"
  mkdir -p "$root/etc/postgresql-common"
  echo "create_main_cluster = false" >"$root/etc/postgresql-common/createcluster.conf"
  # shellcheck disable=SC2086
  DEBIAN_FRONTEND=noninteractive chroot "$root" sh -c \
    "apt-get update -qq && apt-get install -y -qq --no-install-recommends $pkgs" \
    >"$WORK/$name-install.log" 2>&1 || { tail -n 40 "$WORK/$name-install.log" >&2; die "$name: package install failed"; }
  umount_chroot "$root"
  trim_root "$root"
  tar -C "$root" --numeric-owner -c . |
    docker import -c 'CMD ["bash"]' -m "$BASE_IMAGE + $name packages" - "$tag" >/dev/null
  rm -rf --one-file-system "$root"
  # Older preinstalled bases of this image are no longer referenced by a build.
  docker image ls --format '{{.Repository}}:{{.Tag}}' "$repo" | grep -vxF "$tag" |
    xargs -r docker rmi >/dev/null 2>&1 || true
  echo "$tag"
}

build_image() {
  local name="$1" context="$2" base="$3" t0=$SECONDS old_id new_id
  old_id="$(docker image inspect -f '{{.Id}}' "semedge-$name:$TAG" 2>/dev/null || true)"
  log "$name: docker build (FROM $base)"
  if ! docker build "${BUILD_NET_ARGS[@]}" --build-arg "BASE_IMAGE=$base" \
    -t "semedge-$name:$TAG" "$context" >"$WORK/$name-build.log" 2>&1; then
    tail -n 40 "$WORK/$name-build.log" >&2
    die "$name: docker build failed"
  fi
  new_id="$(docker image inspect -f '{{.Id}}' "semedge-$name:$TAG")"
  # The image this tag replaced is kept only while something still uses or names it.
  if [ -n "$old_id" ] && [ "$old_id" != "$new_id" ] &&
    [ -z "$(docker image inspect -f '{{join .RepoTags ""}}' "$old_id" 2>/dev/null)" ]; then
    docker rmi "$old_id" >/dev/null 2>&1 || true
  fi
  log "$name: built semedge-$name:$TAG in $((SECONDS - t0)) s"
}

# --- PostGIS -----------------------------------------------------------------------------------

build_image postgis "$IMAGES_DIR/postgis" "$(base_for postgis "$IMAGES_DIR/postgis/packages.txt")"

# --- runtime for the C++ programs ----------------------------------------------------------------

# Prints the Debian packages that own the shared libraries the given programs load.
# Derived from ldd + dpkg -S at build time, so a new link dependency needs no list edit.
# Libraries that no package owns (e.g. built in the tree) are copied to CONTEXT/lib instead.
runtime_packages() {
  local context="$1"; shift
  local bin lib path cand owner libs=() cands=()
  for bin in "$@"; do
    ldd "$bin" >/dev/null 2>&1 || die "runtime: $bin is not a dynamic executable"
    if ldd "$bin" | grep -q 'not found'; then
      ldd "$bin" | grep 'not found' >&2
      die "runtime: $bin has unresolved libraries"
    fi
  done
  # "libfoo.so.1 => /path/libfoo.so.1 (0x...)" and "/lib64/ld-linux-x86-64.so.2 (0x...)"
  mapfile -t libs < <(for bin in "$@"; do
    ldd "$bin" | awk '$2 == "=>" && $3 ~ /^\// { print $3 } $1 ~ /^\// { print $1 }'
  done | sort -u)
  # dpkg records one spelling of a path; with merged /usr the loader may report the other.
  candidates_of() {
    local p
    for p in "$1" "$(readlink -f "$1")"; do
      printf '%s\n' "$p" "/usr${p#/usr}" "${p#/usr}"
    done | awk '!seen[$0]++'
  }
  for lib in "${libs[@]}"; do
    mapfile -t -O "${#cands[@]}" cands < <(candidates_of "$lib")
  done
  # One dpkg-query call for all paths ("pkg[:arch][, pkg2]: /path"); each call costs a
  # read of dpkg's whole file database.
  declare -A owner_of=()
  while IFS= read -r line; do
    case "$line" in diversion*) continue ;; esac
    path="${line#*: }"
    owner="${line%%: /*}"
    owner="${owner%%,*}"
    owner="${owner%%:*}"
    [ -n "${owner_of[$path]:-}" ] || owner_of[$path]="$owner"
  done < <(dpkg-query -S "${cands[@]}" 2>/dev/null || true)
  for lib in "${libs[@]}"; do
    owner=""
    while IFS= read -r cand; do
      owner="${owner_of[$cand]:-}"
      [ -n "$owner" ] && break
    done < <(candidates_of "$lib")
    if [ -n "$owner" ]; then
      echo "$owner"
    else
      log "runtime: $lib belongs to no package; copying it"
      cp -L "$lib" "$context/lib/"
    fi
  done | sort -u
}

RUNTIME_BINS=()
if [ -n "${SEMEDGE_RUNTIME_BINS:-}" ]; then
  read -r -a RUNTIME_BINS <<<"$SEMEDGE_RUNTIME_BINS"
else
  for b in "$BUILD_DIR"/bin/semedge-*; do
    [ -f "$b" ] && [ -x "$b" ] && RUNTIME_BINS+=("$b")
  done
fi

if [ "${SEMEDGE_SKIP_RUNTIME:-0}" = 1 ]; then
  log "runtime: skipped (SEMEDGE_SKIP_RUNTIME=1)"
elif [ ${#RUNTIME_BINS[@]} -eq 0 ]; then
  log "runtime: no programs in $BUILD_DIR/bin (build first); runtime image not built"
else
  CTX="$WORK/runtime-context"
  mkdir -p "$CTX/bin" "$CTX/lib"
  cp "$IMAGES_DIR/runtime/Dockerfile" "$IMAGES_DIR/runtime/entrypoint.sh" "$IMAGES_DIR/runtime/healthcheck.sh" "$CTX/"
  {
    grep -v '^[[:space:]]*#' "$IMAGES_DIR/runtime/packages.base.txt"
    runtime_packages "$CTX" "${RUNTIME_BINS[@]}"
  } | tr -s ' \t' '\n' | sed '/^$/d' | sort -u >"$CTX/packages.txt"
  for b in "${RUNTIME_BINS[@]}"; do
    cp "$b" "$CTX/bin/"
    strip --strip-unneeded "$CTX/bin/$(basename "$b")" 2>/dev/null || true
  done
  log "runtime: programs: $(cd "$CTX/bin" && echo *)"
  log "runtime: packages: $(tr '\n' ' ' <"$CTX/packages.txt")"
  build_image runtime "$CTX" "$(base_for runtime "$CTX/packages.txt")"
fi

# --- secrets -----------------------------------------------------------------------------------

SECRETS_DIR="$REPO_ROOT/deploy/secrets"
mkdir -p "$SECRETS_DIR"
chmod 700 "$SECRETS_DIR"
for s in db_password db_password_ingest db_password_merge db_password_reconstruct db_password_tiles token_secret; do
  if [ ! -s "$SECRETS_DIR/$s.txt" ]; then
    # Readable inside the containers (non-root users); the directory keeps others out on the host.
    (umask 022; od -An -N32 -tx1 /dev/urandom | tr -d ' \n' >"$SECRETS_DIR/$s.txt")
    log "secrets: generated deploy/secrets/$s.txt"
  fi
done

log "done in $((SECONDS - START_S)) s"
