#!/usr/bin/env python3
"""The fused confidence (mapping/source_fusion.cpp), measured from the
fused sources of generated worlds (generated.py --out's generated.json, one
file or several): with all four engines running, the evidence model's
weights (kWeights: a logistic regression of whether a fused source matched
a true source on the terms of EvidenceTerms, which terms() below mirrors:
its support, placement and triangulation evidence); and for sites where an
engine had no input, the table of how many of each support (which engines
found it) and placement matched (kMeasured). Prints both C++ arrays, and
the reliability of the confidence they give on their own sample (and on
--check files: a sample they were not measured on). The table's confidence
is computed as SupportConfidence does (confidence() below mirrors it): the
sources whose support, among the engines that had input, is this one's, as
(right + 1) / (n + 2) when at least MIN_N; else those with as many engines
agreeing (three and four pooled) and the placement; else as many engines
alone. Standard library only.

  tests/accuracy/generated.py --first-seed 600000 --worlds 60 --out cal-a
  tests/accuracy/generated.py --first-seed 900000 --worlds 40 --out cal-b
  tests/accuracy/calibrate.py cal-a/generated.json --check cal-b/generated.json
"""

import argparse
import collections
import json
import math
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from generated import CONFIDENCE_BINS, ENGINES as SCORED  # noqa: E402 -- the reliability table's bins, the rows scored

MIN_N = 10
L2 = 1.0  # the evidence model's penalty (fit_evidence)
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


def terms(row):
    """EvidenceTerms (source_fusion.h), in its order."""
    has = lambda e: e in row["engines"]  # noqa: E731
    on_wall, triangulation, intensity = row["placement"] == "on_wall", has("triangulation"), has("intensity")
    points, heard = row.get("cluster_size"), row.get("heard_share")
    return [1.0, float(intensity), float(has("raytrace")), float(has("raytrace_plain")), float(triangulation),
            float(on_wall), float(row["placement"] == "unseen"),
            math.log10(max(1, points)) - 3 if triangulation and points is not None else 0.0,
            heard - 0.5 if triangulation and heard is not None else 0.0,
            float(intensity and on_wall), float(not intensity and not triangulation and on_wall)]


def sigmoid(z):
    return 1 / (1 + math.exp(-max(-30.0, min(30.0, z))))


def logistic(weights, row):
    return sigmoid(sum(w * t for w, t in zip(weights, terms(row))))


def fit_evidence(rows, l2=L2, iterations=30):
    """The weights of a logistic regression of right on terms(), by Newton's
    method, with an L2 penalty on all but the intercept (a term a few rows
    carry cannot run off to infinity)."""
    xs, ys = [terms(r) for r in rows], [float(r["right"]) for r in rows]
    k = len(xs[0])
    w = [0.0] * k
    for _ in range(iterations):
        grad = [l2 * w[i] * (i > 0) for i in range(k)]
        hess = [[l2 * (i == j and i > 0) for j in range(k)] for i in range(k)]
        for x, y in zip(xs, ys):
            p = sigmoid(sum(a * b for a, b in zip(w, x)))
            for i in range(k):
                grad[i] += (p - y) * x[i]
                for j in range(k):
                    hess[i][j] += p * (1 - p) * x[i] * x[j]
        step = solve(hess, grad)
        w = [a - b for a, b in zip(w, step)]
        if max(abs(v) for v in step) < 1e-9:
            break
    return w


def solve(a, b):
    """a x = b by Gauss-Jordan elimination with partial pivoting (a is
    positive definite here: the penalty keeps it so)."""
    n = len(b)
    m = [row[:] + [b[i]] for i, row in enumerate(a)]
    for i in range(n):
        pivot = max(range(i, n), key=lambda r: abs(m[r][i]))
        m[i], m[pivot] = m[pivot], m[i]
        for r in range(n):
            if r != i:
                f = m[r][i] / m[i][i]
                m[r] = [u - f * v for u, v in zip(m[r], m[i])]
    return [m[i][n] / m[i][i] for i in range(n)]


def shipped_weights():
    """source_fusion.cpp's kWeights, the model the agent that scored the rows
    ran (if it was built from this tree)."""
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "mapping", "source_fusion.cpp")
    with open(path) as f:
        found = re.search(r"kWeights = \{([^}]*)\}", f.read())
    return [float(v) for v in found.group(1).replace("\n", " ").split(",") if v.strip()]


def reliability(confidence_of, rows, label):
    print("%s: %d fused sources" % (label, len(rows)))
    for lo, hi in zip(CONFIDENCE_BINS, CONFIDENCE_BINS[1:]):
        chosen = [r for r in rows if lo <= confidence_of(r) < hi]
        if chosen:
            print("  confidence %.1f-%.1f: %3d, right %.2f" % (lo, min(hi, 1), len(chosen), sum(r["right"] for r in chosen) / len(chosen)))
    kept = [r for r in rows if confidence_of(r) >= 0.5]
    print("  confidence >= 0.5: %d listed, %d right (%.2f)" % (len(kept), sum(r["right"] for r in kept),
                                                             sum(r["right"] for r in kept) / max(1, len(kept))))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="+", help="generated.json files to fit the weights and count the table on")
    parser.add_argument("--check", nargs="*", default=[], help="generated.json files to check them on")
    args = parser.parse_args()
    rows, worlds = rows_of(args.files)
    counts, weights = fit(rows), fit_evidence(rows)
    print("// %d fused sources of %d generated worlds" % (len(rows), worlds))
    print("static constexpr std::array<double, kEvidenceTerms> kWeights = {")
    print("    " + ", ".join("%.2f" % w for w in weights) + ",")
    print("};")
    print("static constexpr Measured kMeasured[] = {")
    for (key, placement), (right, n) in sorted(counts.items(), key=lambda kv: (-kv[1][1], kv[0])):
        print('    {"%s", "%s", %d, %d},' % (key, placement, right, n))
    print("};")
    check = rows_of(args.check)[0] if args.check else []
    # terms() must be EvidenceTerms: with the shipped weights it gives the
    # confidence the agent gave each row (to the JSON's precision), when the
    # rows were scored by an agent built from this tree.
    shipped = shipped_weights()
    print("shipped kWeights against the rows' confidences: largest difference %.2g over %d rows" % (
        max((abs(logistic(shipped, r) - r["confidence"]) for r in rows + check), default=0), len(rows + check)))
    for name, confidence_of in (("evidence model (all four engines)", lambda r: logistic(weights, r)),
                                ("support table", lambda r: confidence(counts, r))):
        reliability(confidence_of, rows, name + ", measured on")
        if check:
            reliability(confidence_of, check, name + ", checked on")


if __name__ == "__main__":
    main()
