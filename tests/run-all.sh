#!/usr/bin/env bash
# `make test`: the release build and its tests, the AddressSanitizer +
# UndefinedBehaviorSanitizer build and its tests, the fuzz build and its short
# runs. Every phase runs even when an earlier one failed; the exit code is 1
# when any did, and the last lines say which.
#
# What runs beside what, on a 2-core machine:
#   1. the release build, with the container base image made beside it
#      (debootstrap and apt inside Podman wait on the network and the disk);
#   2. the release tests, with the sanitizer and fuzz builds beside them at
#      nice 19: the tests that wait on sockets, containers and browsers leave
#      a third of the CPU idle, and the builds take only that (the tests must
#      hold on a loaded machine anyway);
#   3. the sanitizer tests, then the fuzz runs.
# Usage: tests/run-all.sh BUILD ASAN_BUILD FUZZ_BUILD JOBS CTEST_ARGS...
set -uo pipefail
cd "$(dirname "$0")/.."
build=$1 asan_build=$2 fuzz_build=$3 jobs=$4
shift 4
ctest_args=("$@")
failed=()

# Prefixes each line of a background job, so interleaved logs stay readable.
tag() { sed -u "s/^/[$1] /"; }

containers_prep() {
  # Not a failure here: the container tests say why they cannot run.
  bash deploy/containers-setup.sh || return 0
  podman build -q --format docker -f deploy/Containerfile --build-arg BASE=localhost/debian:bookworm \
    --target runtime-base -t localhost/sonomap-runtime-base:prep . >/dev/null && echo "runtime-base layers built"
}

if command -v podman >/dev/null 2>&1 || [[ $(id -u) -eq 0 ]]; then
  containers_prep 2>&1 | tag containers &
  prep=$!
fi
built=1
make --no-print-directory build BUILD="$build" JOBS="$jobs" || { built=0; failed+=("release build"); }
[[ -n ${prep:-} ]] && wait "$prep"

rc_file=$(mktemp)
trap 'rm -f "$rc_file"' EXIT
{
  nice -n 19 make --no-print-directory build-asan build-fuzz ASAN_BUILD="$asan_build" FUZZ_BUILD="$fuzz_build" \
    JOBS="$jobs" 2>&1
  echo $? >"$rc_file"
} | tag "asan+fuzz build" &
builds=$!
((built)) && { (cd "$build" && ctest "${ctest_args[@]}") || failed+=("release tests"); }
wait "$builds"
[[ $(cat "$rc_file") == 0 ]] || failed+=("asan or fuzz build")

(cd "$asan_build" && ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
  ctest "${ctest_args[@]}" -LE slow) || failed+=("asan tests")
(cd "$fuzz_build" && ctest --output-on-failure -L fuzz -j "$jobs") || failed+=("fuzz runs")

if ((${#failed[@]})); then
  echo "make test: FAILED: ${failed[*]}"
  exit 1
fi
echo "make test: every phase passed"
