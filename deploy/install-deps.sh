#!/usr/bin/env bash
# Installs exactly the Debian 12 packages Sonomap needs to build, test and run.
# Idempotent and quiet when everything is already there; used by the Makefile,
# by .ci/run and by the container image (`--no-browser`: without the browser
# the viewer's tests need and the fuzzing toolchain, for images that only
# build). Needs root (or sudo) only when something is missing.
set -euo pipefail

packages=(
  # toolchain
  g++ cmake ninja-build pkg-config make
  # libraries (see ../README.md, "Dependencies")
  libboost1.81-dev libboost-json1.81-dev
  libeigen3-dev
  libfftw3-dev
  libprotobuf-dev protobuf-compiler
  libsqlite3-dev
  libssl-dev openssl
  libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev
  libsndfile1-dev
  libasound2-dev
  libbz2-dev liblz4-dev libzstd-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  # the fuzz targets (libFuzzer is in clang's runtime)
  clang libclang-rt-14-dev
  # the demo's and the accuracy runner's scripts (standard library only)
  python3
  # ROS 1: the node (ros/sonomap_ros, rospy) and its test's roscore; the bag
  # import's tests write real bags with ROS's own Python tooling (all beside
  # Boost 1.81: robot_agent/README.md, "ROS")
  ros-core python3-rospy python3-visualization-msgs
  python3-rosbag python3-roslz4 python3-sensor-msgs python3-geometry-msgs python3-std-msgs python3-tf2-msgs ros-nav-msgs
  # the viewer's browser tests (driven by playwright-core, never a downloaded browser)
  chromium
)
if [[ ${1:-} == --no-browser ]]; then
  # An image that only builds: no browser for the viewer's tests, no fuzzing toolchain, no ROS tooling.
  keep=()
  for p in "${packages[@]}"; do
    case $p in chromium | clang | libclang-rt-14-dev | python3-ros* | python3-*-msgs | ros-*) ;; *) keep+=("$p") ;; esac
  done
  packages=("${keep[@]}")
fi
# The viewer is built with Node.js and npm: Debian's unless the machine has its own.
command -v npm >/dev/null 2>&1 || packages+=(nodejs npm)

missing=()
for p in "${packages[@]}"; do
  [[ -n $p ]] || continue
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
((${#missing[@]} == 0)) && exit 0

echo "install-deps: installing ${missing[*]}"
sudo=""
if [[ $(id -u) -ne 0 ]]; then
  command -v sudo >/dev/null || { echo "install-deps: need root to install: ${missing[*]}" >&2; exit 1; }
  sudo=sudo
fi
export DEBIAN_FRONTEND=noninteractive
# An apt list older than a day (or none) is refreshed first: a fresh machine has none.
if [[ -z $(find /var/lib/apt/lists -maxdepth 1 -name '*Packages*' -mmin -1440 2>/dev/null | head -1) ]]; then
  $sudo apt-get update -qq
fi
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "install-deps: done"
