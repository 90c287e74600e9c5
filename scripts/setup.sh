#!/usr/bin/env bash
# Installs every Debian package semedge needs to build, test and run.
# Idempotent: packages already present are not touched, so a second run is quick.
# Run as root on Debian 12 (bookworm).
set -euo pipefail

PACKAGES=(
  # toolchain
  build-essential cmake ninja-build pkg-config git ca-certificates clang-14 libclang-rt-14-dev
  # contract and transport
  protobuf-compiler libprotobuf-dev protobuf-compiler-grpc libgrpc++-dev libabsl-dev libssl-dev
  # maths, vision, optimisation
  libeigen3-dev libboost-dev libceres-dev libopencv-core-dev libopencv-imgproc-dev libopencv-calib3d-dev
  libopencv-imgcodecs-dev libgeographiclib-dev
  # BLAS and LAPACK for SuiteSparse's supernodal Cholesky (the merge's large solves): OpenBLAS
  # outranks ATLAS in Debian's alternatives; the serial build, as the workers run one thread.
  # CMakeLists.txt keeps ATLAS, which Debian's Ceres names, out of the link (README, "Merge,
  # reconstruct, serving")
  libopenblas0-serial
  # storage
  libpq-dev postgresql-15 postgresql-15-postgis-3 postgresql-client-15
  # utilities
  nlohmann-json3-dev libspdlog-dev libfmt-dev libgtest-dev libgmock-dev libzstd-dev zstd libcpp-httplib-dev
  libosmium2-dev libprotozero-dev zlib1g-dev libbz2-dev libexpat1-dev
  # the evo cross-check of trajectory errors (PyPI, in a venv)
  python3-venv
  # images built without a registry
  debootstrap
  # tools used by the tests
  python3 python3-grpcio python3-protobuf curl procps
  # the tile server's viewer and the real clients of its tests
  libjs-leaflet gdal-bin python3-grpc-tools chromium
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PACKAGES[@]} packages present"
  exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
  echo "setup: missing packages (${missing[*]}); run as root: sudo $0" >&2
  exit 1
fi

echo "setup: installing ${#missing[@]} packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
# A cluster is created per test in a temp dir; the distribution's default one is not needed.
mkdir -p /etc/postgresql-common
if [ ! -f /etc/postgresql-common/createcluster.conf ] || ! grep -q '^create_main_cluster' /etc/postgresql-common/createcluster.conf; then
  echo "create_main_cluster = false" >> /etc/postgresql-common/createcluster.conf
fi
apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "setup: done"
