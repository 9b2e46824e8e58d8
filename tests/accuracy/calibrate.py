#!/usr/bin/env python3
"""The fused confidence's table (mapping/source_fusion.cpp, kMeasured),
measured: from the fused sources of generated worlds (generated.py --out's
generated.json, one file or several), how many of each support (which
engines found it) and placement matched a true source. Prints the C++
table, and the reliability of the confidence it gives on its own sample
(and on --check files: a sample it was not measured on). The confidence is
computed as SupportConfidence does (confidence() below mirrors it): the
sources whose support, among the engines that had input, is this one's
(all four here), as (right + 1) / (n + 2) when at least MIN_N; else those
with as many engines agreeing (three and four pooled) and the placement;
else as many engines alone. Standard library only.

  tests/accuracy/generated.py --first-seed 600000 --worlds 60 --out cal-a
  tests/accuracy/generated.py --first-seed 900000 --worlds 30 --out cal-b
  tests/accuracy/calibrate.py cal-a/generated.json cal-b/generated.json
"""

import argparse
import collections
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from generated import CONFIDENCE_BINS, ENGINES as SCORED  # noqa: E402 -- the reliability table's bins, the rows scored

MIN_N = 10
ENGINES = [e for e in SCORED if not e.startswith("fused")]  # the engines a fused source's support names


def rows_of(paths):
    rows, worlds = [], 0
    for path in paths:
        with open(path) as f:
            data = json.load(f)
        for world in data["worlds"] if isinstance(data, dict) else data:
            worlds += 1
            rows += world.get("fused", [])
    return rows, worlds


def support(engines):
    return "+".join(sorted(engines))


def fit(rows):
    """{(support, placement): [right, n]} over every support seen."""
    counts = collections.defaultdict(lambda: [0, 0])
    for r in rows:
        count = counts[(support(r["engines"]), r["placement"])]
        count[0] += r["right"]
        count[1] += 1
    return counts


def confidence(counts, row, had_input=ENGINES):
    heard = lambda s: [e for e in s.split("+") if e in had_input]  # noqa: E731
    key = heard(support(row["engines"]))
    if not key:
        return 0.0
    agree = lambda s: min(len(s), 3)  # noqa: E731 -- three and four pooled: both are rare apart
    passes = (lambda s, p: s == key and p == row["placement"],
              lambda s, p: agree(s) == agree(key) and p == row["placement"],
              lambda s, p: agree(s) == agree(key))
    for i, same in enumerate(passes):
        right = n = 0
        for (s, p), (r, k) in counts.items():
            if heard(s) and same(heard(s), p):
                right, n = right + r, n + k
        if n >= MIN_N or (i == len(passes) - 1 and n > 0):
            return (right + 1) / (n + 2)
    return 0.0


def reliability(counts, rows, label):
    print("%s: %d fused sources" % (label, len(rows)))
    for lo, hi in zip(CONFIDENCE_BINS, CONFIDENCE_BINS[1:]):
        chosen = [r for r in rows if lo <= confidence(counts, r) < hi]
        if chosen:
            print("  confidence %.1f-%.1f: %3d, right %.2f" % (lo, min(hi, 1), len(chosen), sum(r["right"] for r in chosen) / len(chosen)))
    kept = [r for r in rows if confidence(counts, r) >= 0.5]
    print("  confidence >= 0.5: %d listed, %d right (%.2f)" % (len(kept), sum(r["right"] for r in kept),
                                                             sum(r["right"] for r in kept) / max(1, len(kept))))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="+", help="generated.json files to measure the table on")
    parser.add_argument("--check", nargs="*", default=[], help="generated.json files to check it on")
    args = parser.parse_args()
    rows, worlds = rows_of(args.files)
    counts = fit(rows)
    print("// %d fused sources of %d generated worlds" % (len(rows), worlds))
    print("static constexpr Measured kMeasured[] = {")
    for (key, placement), (right, n) in sorted(counts.items(), key=lambda kv: (-kv[1][1], kv[0])):
        print('    {"%s", "%s", %d, %d},' % (key, placement, right, n))
    print("};")
    reliability(counts, rows, "measured on")
    if args.check:
        check, _ = rows_of(args.check)
        reliability(counts, check, "checked on")


if __name__ == "__main__":
    main()
