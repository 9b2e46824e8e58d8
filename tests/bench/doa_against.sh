#!/usr/bin/env bash
# DoA speed against an earlier revision, on this machine in one run: builds
# that revision's sonomap-bench-doa in a scratch worktree and runs it and
# this build's in turn (ROUNDS times each), so a ratio compares like with
# like on a shared, noisy machine.
#
#   tests/bench/doa_against.sh REV [BUILD_DIR] [ROUNDS]
#   e.g. tests/bench/doa_against.sh 1fb124c build 3   (the code of 2026-12-14)
set -euo pipefail
rev=${1:?usage: doa_against.sh REV [BUILD_DIR] [ROUNDS]}
build=${2:-build}
rounds=${3:-3}
root=$(cd "$(dirname "$0")/../.." && pwd)
here=$root/$build/bin/sonomap-bench-doa
[[ -x $here ]] || { echo "doa_against: $here is not built (make build)" >&2; exit 1; }
scratch=${TMPDIR:-/tmp}/sonomap-doa-$(git -C "$root" rev-parse --short "$rev")
if [[ ! -x $scratch/build/bin/sonomap-bench-doa ]]; then
  rm -rf "$scratch"
  git -C "$root" worktree add -f --detach "$scratch" "$rev" >/dev/null
  cmake -S "$scratch" -B "$scratch/build" -DCMAKE_BUILD_TYPE=RelWithAsserts -DSONOMAP_WEB=OFF >/dev/null
  cmake --build "$scratch/build" -j "$(nproc)" --target sonomap-bench-doa >/dev/null
fi
then_bin=$scratch/build/bin/sonomap-bench-doa
filter='BM_(Srp|SrpPhat|Music|StftOnly)(/10)?$'
times() {  # name -> ms, one line each
  "$1" --benchmark_filter="$filter" --benchmark_time_unit=ms 2>/dev/null |
    awk '$1 ~ /^BM_/ && $5 == "ms" { print $1, $4 }'
}
declare -A then_ms now_ms
for ((r = 0; r < rounds; ++r)); do
  while read -r name ms; do then_ms[$name]+="$ms "; done < <(times "$then_bin")
  while read -r name ms; do now_ms[$name]+="$ms "; done < <(times "$here")
done
median() { tr ' ' '\n' <<<"$1" | grep . | sort -g | awk '{ v[NR] = $1 } END { print v[int((NR + 1) / 2)] }'; }
printf '%-16s %12s %12s %8s\n' benchmark "$rev ms" "now ms" speedup
for name in BM_StftOnly BM_Srp/10 BM_SrpPhat/10 BM_Music/10; do
  a=$(median "${then_ms[$name]}"); b=$(median "${now_ms[$name]}")
  printf '%-16s %12.2f %12.2f %7.2fx\n' "$name" "$a" "$b" "$(awk -v a="$a" -v b="$b" 'BEGIN { print a / b }')"
done
echo "(CPU ms per second of 16-channel audio at 48 kHz, 360 azimuths, scans of 10 frames; median of $rounds rounds each, taken in turn)"
