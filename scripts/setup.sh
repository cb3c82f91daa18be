#!/usr/bin/env bash
# Makes a Debian 12 machine ready for Lucent and builds it: installs the Debian packages below
# when any is missing (apt-get update and install, once), configures with CMake (Ninja, Release)
# into build/ and builds with two jobs. Running it again installs nothing and only rebuilds what
# changed.
#
# Usage: scripts/setup.sh [--no-install] [--no-build] [--configure-only]
#   --no-install      do not check or install packages      (or LUCENT_SKIP_INSTALL=1)
#   --no-build        install only; no configure, no build  (or LUCENT_SKIP_BUILD=1)
#   --configure-only  install and configure, do not build
# Environment: LUCENT_BUILD_DIR (default build), LUCENT_JOBS (default 2: a 2-core machine).
set -euo pipefail

script="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/$(basename "${BASH_SOURCE[0]}")"
cd "$(dirname "${script}")/.."

readonly PACKAGES=(
  # The libraries (docs/architecture.md says which layer uses which).
  libtbb-dev libceres-dev libeigen3-dev libopenvdb-dev libboost-dev libboost-iostreams-dev
  libhdf5-dev libopenexr-dev libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev
  libgtest-dev libgmock-dev libbenchmark-dev libyaml-cpp-dev libcli11-dev nlohmann-json3-dev
  libspdlog-dev libfmt-dev
  # The tools.
  cmake g++ ninja-build make python3
  python3-numpy python3-scipy python3-h5py python3-yaml  # scripts/scipy_fit.py (bench.sh, tests/scipy_baseline)
)

install=${LUCENT_SKIP_INSTALL:+no}
install=${install:-yes}
build=${LUCENT_SKIP_BUILD:+no}
build=${build:-yes}
configure=${build}
build_dir=${LUCENT_BUILD_DIR:-build}
jobs=${LUCENT_JOBS:-2}

while (($# > 0)); do
  case "$1" in
    --no-install) install=no ;;
    --no-build) build=no; configure=no ;;
    --configure-only) build=no; configure=yes ;;
    -h|--help) sed -n '2,/^set -euo/{/^set -euo/d;s/^# \{0,1\}//;p}' "${script}"; exit 0 ;;
    *) echo "setup.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done

log() { echo "setup.sh: $*"; }

# Prints the packages of PACKAGES that dpkg does not list as installed.
missing_packages() {
  local pkg status
  for pkg in "${PACKAGES[@]}"; do
    status=$(dpkg-query -W -f='${Status}' "${pkg}" 2>/dev/null || true)
    if [[ "${status}" != "install ok installed" ]]; then
      echo "${pkg}"
    fi
  done
}

if [[ "${install}" == yes ]]; then
  if ! command -v dpkg-query >/dev/null; then
    echo "setup.sh: dpkg-query not found: this script installs Debian packages (Debian 12);" \
      "install the packages listed in scripts/setup.sh (PACKAGES) by hand and run it with --no-install" >&2
    exit 1
  fi
  mapfile -t missing < <(missing_packages)
  if ((${#missing[@]} > 0)); then
    log "installing ${#missing[@]} missing package(s): ${missing[*]}"
    sudo=()
    if [[ "$(id -u)" != 0 ]]; then
      if ! command -v sudo >/dev/null; then
        echo "setup.sh: not root and no sudo: cannot install ${missing[*]}" >&2
        exit 1
      fi
      sudo=(sudo)
    fi
    "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update
    "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      "${missing[@]}"
    mapfile -t still_missing < <(missing_packages)
    if ((${#still_missing[@]} > 0)); then
      echo "setup.sh: still missing after apt-get install: ${still_missing[*]}" >&2
      exit 1
    fi
  else
    log "all ${#PACKAGES[@]} packages are installed"
  fi
fi

if [[ "${configure}" == yes ]]; then
  if [[ -f "${build_dir}/CMakeCache.txt" ]]; then
    # Keep the generator and settings the build directory was made with.
    cmake -S . -B "${build_dir}"
  else
    cmake -S . -B "${build_dir}" -G Ninja -DCMAKE_BUILD_TYPE=Release
  fi
fi

if [[ "${build}" == yes ]]; then
  cmake --build "${build_dir}" -j"${jobs}"
  log "built into ${build_dir}/"
fi
