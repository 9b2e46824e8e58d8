#!/usr/bin/env python3
"""The fused confidence's table (mapping/source_fusion.cpp,
SupportConfidence), measured: from the fused sources of generated worlds
(generated.py --out's generated.json, one file or several), the share of
each support (which engines found it) and placement that matched a true
source, as (right + 1) / (n + 2). A pair seen at least MIN_N times has its
own entry; the rest are pooled by how many engines agree (1, 2, 3 or 4) and
placement, then by count alone. Prints the C++ tables, and the reliability
of the table on its own sample (and on --check files: a sample it was not
measured on). Standard library only.

  tests/accuracy/generated.py --first-seed 600000 --worlds 60 --out cal-a
  tests/accuracy/generated.py --first-seed 500000 --worlds 24 --out cal-b
  tests/accuracy/calibrate.py cal-a/generated.json cal-b/generated.json
"""

import argparse
import collections
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from generated import CONFIDENCE_BINS  # noqa: E402 -- the reliability table's bins

MIN_N = 10


def rows_of(paths):
    rows, worlds = [], 0
    for path in paths:
        with open(path) as f:
            data = json.load(f)
        for world in data["worlds"] if isinstance(data, dict) else data:
            worlds += 1
            rows += world.get("fused", [])
    return rows, worlds


def support(row):
    return "+".join(sorted(row["engines"]))


def agree(row):
    return min(len(row["engines"]), 3)  # three and four pooled: both are rare apart


def fit(rows):
    tables = [collections.defaultdict(lambda: [0, 0]) for _ in range(3)]
    for r in rows:
        for table, key in zip(tables, ((support(r), r["placement"]), (agree(r), r["placement"]), agree(r))):
            table[key][0] += r["right"]
            table[key][1] += 1
    return tables


def confidence(tables, row):
    for table, key in zip(tables, ((support(row), row["placement"]), (agree(row), row["placement"]), agree(row))):
        right, n = table.get(key, (0, 0))
        if n >= MIN_N or table is tables[2]:
            return (right + 1) / (n + 2)


def reliability(tables, rows, label):
    print("%s: %d fused sources" % (label, len(rows)))
    for lo, hi in zip(CONFIDENCE_BINS, CONFIDENCE_BINS[1:]):
        chosen = [r for r in rows if lo <= confidence(tables, r) < hi]
        if chosen:
            print("  confidence %.1f-%.1f: %3d, right %.2f" % (lo, min(hi, 1), len(chosen), sum(r["right"] for r in chosen) / len(chosen)))
    kept = [r for r in rows if confidence(tables, r) >= 0.5]
    print("  confidence >= 0.5: %d listed, %d right (%.2f)" % (len(kept), sum(r["right"] for r in kept),
                                                             sum(r["right"] for r in kept) / max(1, len(kept))))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="+", help="generated.json files to measure the table on")
    parser.add_argument("--check", nargs="*", default=[], help="generated.json files to check it on")
    args = parser.parse_args()
    rows, worlds = rows_of(args.files)
    tables = fit(rows)
    print("// %d fused sources of %d generated worlds" % (len(rows), worlds))
    print("static constexpr BySupport kBySupport[] = {")
    for (key, placement), (right, n) in sorted(tables[0].items(), key=lambda kv: (-kv[1][1], kv[0])):
        if n >= MIN_N:
            print('    {"%s", "%s", %d, %d},' % (key, placement, right, n))
    print("};\nstatic constexpr ByAgreement kByAgreement[] = {")
    for (count, placement), (right, n) in sorted(tables[1].items()):
        print('    {%d, "%s", %d, %d},' % (count, placement, right, n))
    print("};\nstatic constexpr ByAgreement kByCount[] = {")
    for count, (right, n) in sorted(tables[2].items()):
        print('    {%d, "", %d, %d},' % (count, right, n))
    print("};")
    reliability(tables, rows, "measured on")
    if args.check:
        check, _ = rows_of(args.check)
        reliability(tables, check, "checked on")


if __name__ == "__main__":
    main()
