#!/usr/bin/env bash
# Installs every Debian 12 package semmap needs to build, run and test.
# Idempotent: packages already installed are skipped; apt-get update runs only
# when something is missing. Run as root (or with sudo available).
set -euo pipefail

# The engine (PCL, Eigen, Boost), semmapd (gRPC, protobuf, Abseil, spdlog,
# toml++, SQLite, Boost.Program_options for the flags),
# semmapctl and the tests (GoogleTest, Python for the scripts' checks), the
# Python client (Debian's grpcio and protobuf for /usr/bin/python3, pytest; h2
# for the test that speaks raw HTTP/2 to semmapd; pip, venv and setuptools to
# install it as a package),
# the dashboard's browser test (Chromium), the fuzz targets (clang and its
# libFuzzer runtime, tests/fuzz), PROJ for the WGS84 export of georeferenced
# maps and GDAL's ogrinfo, which reads that export back in a test, libpq for
# maps in PostgreSQL and the PostgreSQL server (with PostGIS) the tests start
# a throwaway cluster of (tests/support/pg_cluster.sh).
packages=(
  build-essential cmake ninja-build ccache pkg-config git
  libpcl-dev libeigen3-dev libboost-dev libboost-program-options-dev
  libgrpc++-dev libabsl-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc
  libspdlog-dev libtomlplusplus-dev libsqlite3-dev libpq-dev postgresql postgresql-15-postgis-3
  libgtest-dev libgmock-dev
  nlohmann-json3-dev libpng-dev libssl-dev openssl
  libproj-dev gdal-bin
  python3 python3-grpcio python3-protobuf python3-pytest python3-h2
  python3-pip python3-venv python3-setuptools
  chromium
  clang-14 libclang-rt-14-dev
)
# The dashboard's browser test runs on Node (playwright-core from npm, which
# tests/web installs itself). A Node from elsewhere (e.g. NodeSource's, which
# bundles npm) is used as it is; Debian's packages otherwise.
command -v node > /dev/null || packages+=(nodejs)
command -v npm > /dev/null || packages+=(npm)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if ((${#missing[@]} == 0)); then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

SUDO=""
if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi
echo "install-deps: installing ${missing[*]}"
$SUDO apt-get update -q
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
