#!/usr/bin/env python3
"""Every engine scored on worlds drawn at random (sonomap-agent world, the
distribution of robot_agent/scenarios/FORMAT.md, "Generated worlds"), not on
the shipped ones. For each world: draw it, simulate its whole session into a
frames file, map it offline with the server's engines (sonomap-agent sources,
REST's answers byte for byte), score each engine against the audible true
sources (scoring.py's rule: greedy nearest within 1 m). The first seed is
drawn at run time and printed, so any run can be repeated with --first-seed.

Reported per engine, for the fused answer (mapping/source_fusion.h: the
sources of confidence 0.5 and more) and for every fused candidate, over all
worlds and per floor-plan class: recall over audible sources (and over
those within 0.5 m of a wall), precision (detections matched to any true
source, audible or not, over all detections), position error (median, p90)
of the audible ones found, level error (median |dB|) and direction error
(median, and the share within 30 degrees, of the directional sources
whose front sector was observed: an omni source has no main radiation
direction, whatever its orientation_deg says); the fused candidates' reliability (how often a source of
each confidence, and of each support, is right; calibrate.py measures the
table from these rows); and with --pairs N, N
two-session pairs of one world (every source on in the first, one audible
source gone in the second): whether the fused changes say it disappeared,
and whether anything appeared; and the same two sessions the other way
round (the source switched on): whether it appeared, and whether anything
disappeared. Standard library only.

  tests/accuracy/generated.py --build build --worlds 8                 # make test's sample
  tests/accuracy/generated.py --build build --worlds 40 --pairs 40 --out report   # make report's
  tests/accuracy/generated.py --build build --worlds 3 --first-seed 1234567

It fails (exit 1) when a world cannot be drawn, simulated or mapped, or an
engine's answer is not a list of sources: the pipeline must hold on any
world. The issue's accuracy bars are not checked here yet: the engines do
not meet them (the table says by how much).
"""

import argparse
import concurrent.futures
import json
import math
import os
import random
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import scoring  # noqa: E402

ENGINES = ["intensity", "raytrace", "raytrace_plain", "triangulation", "fused", "fused_candidates"]
# Each row's list in `sonomap-agent sources --out`: fused is the site's answer
# (the sources of confidence kFusedConfidence and more), fused_candidates
# every fused source, the doubtful too (REST's ?min_confidence=0).
FILES = {e: e + ".sources.json" for e in ENGINES}
FILES["fused_candidates"] = "fused.candidates.json"
CONFIDENCE_BINS = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0001]
NEAR_WALL_M = 0.5  # the "within 0.5 m of a wall": the three-layer engine's own bar


def run(cmd):
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(" ".join(cmd) + " exited " + str(done.returncode) + ": " + (done.stderr or done.stdout).strip())
    return done.stdout


def one_world(agent, seed, tmp):
    world = os.path.join(tmp, "world-%d.json" % seed)
    frames = os.path.join(tmp, "world-%d.frames" % seed)
    out = os.path.join(tmp, "world-%d" % seed)
    run([agent, "world", "--seed", str(seed), "--out", world])
    run([agent, "simulate", "--quiet", "--scenario", world, "--out", frames])
    run([agent, "sources", frames, "--out", out, "--quiet"])
    return score_world(seed, world, out)


def score_world(seed, world, out):
    """Scores `sonomap-agent sources`' answers in folder `out` against the
    scenario file `world` (so that stored frames can be mapped and scored
    again without simulating them again)."""
    with open(world) as f:
        scenario = json.load(f)
    truth = [s for s in scenario["sources"] if s.get("audible")]
    result = {"seed": seed, "name": scenario["name"], "class": scenario["name"].split("-")[1],
              "sources": len(scenario["sources"]), "audible": len(truth), "engines": {}}
    near_wall = [scoring.wall_distance_m(scenario, t["position"]) <= NEAR_WALL_M for t in truth]
    directional = [scoring.has_main_direction(t) for t in truth]
    for engine in ENGINES:
        with open(os.path.join(out, FILES[engine])) as f:
            detections = json.load(f)
        if not isinstance(detections, list) or any("x" not in d or "y" not in d for d in detections):
            raise RuntimeError("seed %d: %s's answer is not a list of sources" % (seed, engine))
        # Precision counts a detection of any true source as right (an
        # inaudible one heard after all is not a false source).
        everyone = scoring.match(detections, scenario["sources"])
        result["engines"][engine] = dict(scoring.score_run(detections, truth), reported=len(detections), right=len(everyone))
        for row, near, axis in zip(result["engines"][engine]["sources"], near_wall, directional):
            row["near_wall"] = near
            row["directional"] = axis
        if engine == "fused_candidates":
            # Each fused source: its confidence, its support and evidence, and whether it is right.
            hit = {i for i, _, _ in everyone}
            result["fused"] = [{"confidence": d["confidence"], "engines": d.get("engines", []), "placement": d.get("placement"),
                                "cluster_size": d.get("cluster_size"), "heard_share": d.get("heard_share"), "right": i in hit}
                               for i, d in enumerate(detections)]
    return result


def one_pair(agent, seed, tmp):
    """Two sessions of one generated world, every source on throughout the
    first; one audible source (drawn from the seed) gone in the second. The
    fused changes from the first to the second must say it disappeared, and
    nothing appeared; from the second to the first, that it appeared, and
    nothing disappeared."""
    world = os.path.join(tmp, "pair-%d.json" % seed)
    run([agent, "world", "--seed", str(seed), "--out", world])
    with open(world) as f:
        scenario = json.load(f)
    audible = [i for i, s in enumerate(scenario["sources"]) if s.get("audible")]
    if not audible:
        return {"seed": seed, "pair": None}
    for s in scenario["sources"]:
        s["active"] = [[0, None]]
    gone = random.Random(seed).choice(audible)
    before, after = dict(scenario), dict(scenario)
    after["sources"] = [s for i, s in enumerate(scenario["sources"]) if i != gone]
    files = []
    for name, body, sim_seed in (("a", before, 1), ("b", after, 2)):
        path = os.path.join(tmp, "pair-%d-%s.json" % (seed, name))
        with open(path, "w") as f:
            json.dump(body, f)
        files.append(os.path.join(tmp, "pair-%d-%s.frames" % (seed, name)))
        run([agent, "simulate", "--quiet", "--scenario", path, "--seed", str(sim_seed), "--out", files[-1]])
    where = scenario["sources"][gone]["position"]
    near = lambda c: math.hypot(c["x"] - where[0], c["y"] - where[1]) <= scoring.MATCH_RADIUS_M  # noqa: E731

    def changes_of(frames, name):
        out = os.path.join(tmp, "pair-%d-%s" % (seed, name))
        run([agent, "sources"] + frames + ["--out", out, "--quiet"])
        with open(os.path.join(out, "fused.changes-1-2.json")) as f:
            return json.load(f)["changes"]

    changes = changes_of(files, "off")
    kinds = [c["kind"] for c in changes if near(c["to"] or c["from"])]
    switched_on = changes_of(files[::-1], "on")  # the second session first: the source comes on
    kinds_on = [c["kind"] for c in switched_on if near(c["to"] or c["from"])]
    return {"seed": seed, "pair": {"gone": scenario["sources"][gone]["id"], "reported_gone": "disappeared" in kinds,
                                   "appeared": sum(c["kind"] == "appeared" for c in changes),
                                   "kinds": sorted(set(c["kind"] for c in changes)),
                                   "reported_on": "appeared" in kinds_on,
                                   "disappeared_when_on": sum(c["kind"] == "disappeared" for c in switched_on)}}


def percentile(values, q):
    values = sorted(values)
    if not values:
        return None
    return values[min(len(values) - 1, int(math.ceil(q * len(values))) - 1)]


def summarise(results, engine):
    truth = sum(r["audible"] for r in results)
    found = sum(r["engines"][engine]["detected"] for r in results)
    reported = sum(r["engines"][engine]["reported"] for r in results)
    right = sum(r["engines"][engine]["right"] for r in results)
    near = [s for r in results for s in r["engines"][engine]["sources"] if s.get("near_wall")]
    rows = [s for r in results for s in r["engines"][engine]["sources"] if s["detected"]]
    errors = [s["error_m"] for s in rows]
    levels = [abs(s["level_error_db"]) for s in rows if "level_error_db" in s]
    # An omni source has no main radiation direction to find (its
    # orientation_deg changes nothing it radiates): only the others count.
    directions = [s["direction_error_deg"] for s in rows
                  if "direction_error_deg" in s and s.get("front_observed") and s.get("directional", True)]
    return {
        "audible": truth, "found": found, "reported": reported,
        "recall": found / truth if truth else None,
        "near_wall": len(near), "near_wall_found": sum(s["detected"] for s in near),
        "near_wall_recall": sum(s["detected"] for s in near) / len(near) if near else None,
        "precision": right / reported if reported else None,
        "median_error_m": percentile(errors, 0.5), "p90_error_m": percentile(errors, 0.9),
        "median_level_error_db": percentile(levels, 0.5),
        "median_direction_error_deg": percentile(directions, 0.5), "directions": len(directions),
        "direction_within_30": sum(d <= 30 for d in directions) / len(directions) if directions else None,
    }


def fmt(v, pattern):
    return "-" if v is None else pattern % v


def table(results):
    lines = ["| engine | class | worlds | recall (audible) | within %.1f m of a wall | precision | position median / p90 (m) | level error median (dB) | direction median (directional, front seen) | direction within 30° |" % NEAR_WALL_M,
             "|---|---|---|---|---|---|---|---|---|---|"]
    classes = sorted({r["class"] for r in results})
    for engine in ENGINES:
        for cls in ["all"] + classes:
            chosen = [r for r in results if cls == "all" or r["class"] == cls]
            s = summarise(chosen, engine)
            lines.append("| %s | %s | %d | %s (%d/%d) | %s (%d/%d) | %s (%d reported) | %s / %s | %s | %s (%d) | %s |" % (
                engine, cls, len(chosen), fmt(s["recall"], "%.2f"), s["found"], s["audible"],
                fmt(s["near_wall_recall"], "%.2f"), s["near_wall_found"], s["near_wall"],
                fmt(s["precision"], "%.2f"), s["reported"], fmt(s["median_error_m"], "%.2f"), fmt(s["p90_error_m"], "%.2f"),
                fmt(s["median_level_error_db"], "%.1f"), fmt(s["median_direction_error_deg"], "%.0f"), s["directions"],
                fmt(s["direction_within_30"], "%.2f")))
    return "\n".join(lines)


def reliability(results):
    """Fused sources by confidence: how many, and how many were right. A
    calibrated confidence c is right about c of the time."""
    rows = [f for r in results for f in r.get("fused", [])]
    lines = ["| confidence | fused sources | right | right share |", "|---|---|---|---|"]
    for lo, hi in zip(CONFIDENCE_BINS, CONFIDENCE_BINS[1:]):
        chosen = [f for f in rows if lo <= f["confidence"] < hi]
        right = sum(f["right"] for f in chosen)
        lines.append("| %.1f-%.1f | %d | %d | %s |" % (lo, min(hi, 1.0), len(chosen), right,
                                                       fmt(right / len(chosen) if chosen else None, "%.2f")))
    lines += ["", "| support (engines) | fused sources | right | right share |", "|---|---|---|---|"]
    supports = {}
    for f in rows:
        supports.setdefault("+".join(f["engines"]), []).append(f["right"])
    for key in sorted(supports, key=lambda k: (-len(supports[k]), k)):
        hits = supports[key]
        lines.append("| %s | %d | %d | %.2f |" % (key, len(hits), sum(hits), sum(hits) / len(hits)))
    return "\n".join(lines)


def run_all(job, agent, seeds, jobs, label, failures, describe):
    """job(agent, seed, folder) for every seed, `jobs` at a time, each result
    printed as it ends (describe(result)); a failure is printed and added to
    `failures`. The results, by seed."""
    results = []
    with tempfile.TemporaryDirectory(prefix="sonomap-generated-") as tmp:
        with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(job, agent, seed, tmp): seed for seed in seeds}
            for done, future in enumerate(concurrent.futures.as_completed(futures), 1):
                seed = futures[future]
                try:
                    r = future.result()
                    results.append(r)
                    print("[%s%d/%d] seed %d: %s" % (label, done, len(seeds), seed, describe(r)), flush=True)
                except Exception as e:  # noqa: BLE001 -- reported, then the run fails
                    failures.append("%sseed %d: %s" % (label, seed, e))
                    print("[%s%d/%d] seed %d: FAILED: %s" % (label, done, len(seeds), seed, e), flush=True)
    return sorted(results, key=lambda r: r["seed"])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", default="build")
    parser.add_argument("--worlds", type=int, default=8)
    parser.add_argument("--first-seed", type=int, help="the first world's seed (default: drawn now, and printed)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    parser.add_argument("--out", help="folder for generated.md and generated.json")
    parser.add_argument("--pairs", type=int, default=0,
                        help="also this many two-session pairs (one source switched off between), scored on the fused changes")
    args = parser.parse_args()
    agent = os.path.join(args.build, "bin", "sonomap-agent")
    first = args.first_seed if args.first_seed is not None else random.SystemRandom().randrange(0, 10**9)
    seeds = list(range(first, first + max(args.worlds, args.pairs)))  # the pairs' worlds are the first ones
    print("generated worlds: seeds %d..%d (repeat with --first-seed %d --worlds %d --pairs %d)" % (
        seeds[0], seeds[-1], first, args.worlds, args.pairs), flush=True)
    failures = []
    results = run_all(one_world, agent, seeds[:args.worlds], args.jobs, "", failures, lambda r: "%s, %d sources (%d audible): %s" % (
        r["name"], r["sources"], r["audible"],
        ", ".join("%s %d/%d" % (e, r["engines"][e]["detected"], r["audible"]) for e in ENGINES)))
    text = table(results) + "\n\n" + reliability(results) if results else "(no world ran)"
    pairs = []
    if args.pairs:
        pairs = [r for r in run_all(one_pair, agent, seeds[:args.pairs], args.jobs, "pair ", failures, lambda r: str(r["pair"]))
                 if r["pair"]]
        right = [p for p in pairs if p["pair"]["reported_gone"] and p["pair"]["appeared"] == 0]
        text += ("\n\nTwo sessions, one source switched off between (fused changes): %d pairs; the source reported "
                 "disappeared in %d, something appeared in %d; both right in %d (%s)." % (
                     len(pairs), sum(p["pair"]["reported_gone"] for p in pairs), sum(p["pair"]["appeared"] > 0 for p in pairs),
                     len(right), fmt(len(right) / len(pairs) if pairs else None, "%.2f")))
        right_on = [p for p in pairs if p["pair"]["reported_on"] and p["pair"]["disappeared_when_on"] == 0]
        text += (" The other way round (the source switched on): it appeared in %d, something disappeared in %d; "
                 "both right in %d (%s)." % (
                     sum(p["pair"]["reported_on"] for p in pairs), sum(p["pair"]["disappeared_when_on"] > 0 for p in pairs),
                     len(right_on), fmt(len(right_on) / len(pairs) if pairs else None, "%.2f")))
    print(text)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "generated.md"), "w") as f:
            f.write("# Engines on generated worlds\n\nSeeds %d..%d (`tests/accuracy/generated.py --first-seed %d --worlds %d`).\n\n%s\n"
                    % (seeds[0], seeds[-1], first, args.worlds, text))
        with open(os.path.join(args.out, "generated.json"), "w") as f:
            json.dump({"first_seed": first, "worlds": results, "pairs": pairs,
                       "summary": {e: summarise(results, e) for e in ENGINES}}, f, indent=1)
    for failure in failures:
        print("FAILED " + failure, file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
