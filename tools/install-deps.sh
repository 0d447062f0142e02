#!/usr/bin/env bash
# Installs every Debian package canyon needs to build, test and benchmark. Idempotent.
#   tools/install-deps.sh            build, test, benchmark (CI)
#   tools/install-deps.sh --train    also what tools/skyseg/train_skyseg.py needs (torch 1.13,
#                                    onnx 1.12, OpenCV's Python binding); the C++ build does not
set -euo pipefail

packages=(
  # toolchain
  build-essential cmake ninja-build pkg-config git clang-14 libclang-rt-14-dev
  clang-format clang-tidy
  # core maths
  libeigen3-dev libceres-dev libgeographiclib-dev
  # drivers / daemon / tools
  zlib1g-dev libserialport-dev libpcap-dev libsystemd-dev cyclonedds-dev cyclonedds-tools
  libopencv-dev libyaml-cpp-dev libspdlog-dev libfmt-dev libcli11-dev libreaderwriterqueue-dev
  # the EGM96 geoid grid for NMEA altitudes (/usr/share/proj/egm96_15.gtx)
  proj-data
  # tests and benchmarks (libproj25: PROJ's vgridshift is the geoid test's oracle)
  libgtest-dev libgmock-dev libbenchmark-dev rtklib can-utils systemd python3-numpy libproj25
  # gpsd reading canyond's NMEA (daemon_gpsd_test: gpsfake)
  gpsd gpsd-clients
)
if [[ ${1:-} == --train ]]; then
  packages+=(python3-torch python3-onnx python3-opencv)
fi

sudo_cmd=()
if [[ $(id -u) -ne 0 ]]; then sudo_cmd=(sudo); fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [[ ${#missing[@]} -eq 0 ]]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -q
"${sudo_cmd[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
