#!/usr/bin/env python3
"""The accuracy runner: for each scenario and seed, runs the real pipeline
(a simulated sonomap-agent streaming to a sonomap-server on a fresh
database), fetches every method's sources over REST (all four engines map
the same frames), scores them against the scenario's truth (scoring.py,
FORMAT.md's rule) and writes REPORT/accuracy.md, REPORT/accuracy.json and
the renders. With --check it exits 1 when a run misses a bar: the
Intensity-maps issue's for intensity on paper 1's worlds, the Ray-tracing
issue's for raytrace on paper 2's. Standard library only.

  tests/accuracy/run_accuracy.py                                # paper 1's worlds, 3 seeds
  tests/accuracy/run_accuracy.py --scenarios paper2 --seeds 5   # paper 2's worlds, its 5 Monte-Carlo runs
  tests/accuracy/run_accuracy.py --scenarios room-1src --seeds 1 --check
"""

import argparse
import concurrent.futures
import json
import os
import re
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import harness  # noqa: E402
import scoring  # noqa: E402

PAPER1 = ["corridor-3src", "corridor-2src", "room-1src"]
PAPER2 = ["room7x4-onwall-2src", "room7x4-onwall-3src", "room7x4-onwall-4src", "room7x4-isolated",
          "room7x4-lowwalls-1src", "room7x4-lowwalls-2src", "room7x4-mixed", "corridor-reflective"]
SUITES = {"paper1": PAPER1, "paper2": PAPER2, "all": PAPER1 + PAPER2}
METHODS = ["intensity", "raytrace", "raytrace_plain", "triangulation"]
RAY_METHODS = METHODS[1:]

# The Intensity-maps issue's bars (intensity on paper 1's worlds, every run).
BARS = {"mean_error_m": 0.15, "max_error_m": 0.25, "direction_error_deg": 30.0}
# The Ray-tracing issue's (raytrace on paper 2's worlds): every source, no
# false positive in every run; RMS error per scenario over the seeds; and
# better than both baselines in RMS error or in detection (more sources
# found, or as many with fewer false ones).
RAY_BARS = {"rms_error_m": 0.10}


def run_one(build_dir, scenario_name, seed, methods):
    """One agent run on a fresh server; one result per method."""
    path = harness.scenario_path(scenario_name)
    with open(path) as f:
        scenario = json.load(f)
    results = []
    with tempfile.TemporaryDirectory(prefix="sonomap-accuracy-") as tmp:
        with harness.Server(build_dir, os.path.join(tmp, "sonomap.db")) as server:
            started = time.monotonic()
            frames = os.path.join(tmp, "frames.sonomap")
            out = harness.run_agent(build_dir, server, path, "accuracy", "r1", os.path.join(tmp, "spool.db"),
                                    seed=seed, extra=("--out", frames))
            seconds = float(re.search(r"from ([0-9.]+) s of sensor data", out).group(1))
            wall = time.monotonic() - started
            # What the mapping stands on: the robot's pose and its audio scans.
            loc = re.search(r"localisation vs ground truth: RMS ([0-9.]+) m / ([0-9.]+) deg \(max ([0-9.]+) m / ([0-9.]+) deg\)", out)
            localisation = ({"rms_m": float(loc.group(1)), "rms_deg": float(loc.group(2)), "max_m": float(loc.group(3)),
                             "max_deg": float(loc.group(4))} if loc else None)
            csv = subprocess.run([harness.binary(build_dir, "sonomap-agent"), "frames", frames, "--csv"],
                                 capture_output=True, text=True, check=True).stdout
            doa = scoring.doa_errors(scoring.parse_frames_csv(csv), scoring.active_sources(scenario, seconds))
            for method in methods:
                status, body, _ = server.request(f"/api/v1/sites/accuracy/sources?method={method}")
                note = None
                if status == 404:  # the frames cannot make this map; it says why
                    sources, note = [], json.loads(body).get("error")
                elif status != 200:
                    raise RuntimeError(f"sources of {method}: {status} {body[:300]!r}")
                else:
                    sources = json.loads(body)
                rays = (server.get_json(f"/api/v1/sites/accuracy/rays?method={method}")["counts"]
                        if method in RAY_METHODS else None)
                query = "?rays=all" if method in ("raytrace", "raytrace_plain") else ""
                png_status, png, _ = server.request(f"/api/v1/sites/accuracy/layers/{method}.png{query}")
                result = scoring.score_run(sources, scoring.active_sources(scenario, seconds))
                result.update(scenario=scenario_name, seed=seed, method=method, sensor_s=seconds, wall_s=wall,
                              detections=sources, note=note, ray_counts=rays, localisation=localisation, doa=doa)
                results.append((result, png if png_status == 200 else None))
    return results


def failures(result):
    """The bars one run misses."""
    out = []
    where = f"{result['scenario']} seed {result['seed']} {result['method']}"
    if result["method"] == "intensity" and result["scenario"] in PAPER1:
        if result["detected"] < result["true_sources"]:
            out.append(f"{where}: {result['detected']} of {result['true_sources']} sources detected")
        if result["false_positives_top_n"]:
            out.append(f"{where}: {result['false_positives_top_n']} false positives among the top {result['true_sources']}")
        for key in ("mean_error_m", "max_error_m"):
            if result[key] is not None and result[key] > BARS[key]:
                out.append(f"{where}: {key} {result[key]:.3f} > {BARS[key]}")
        for s in result["sources"]:
            if s.get("front_observed") and s.get("direction_error_deg", 0) > BARS["direction_error_deg"]:
                out.append(f"{where}: {s['id']} direction off by {s['direction_error_deg']:.0f} deg (front seen)")
    if result["method"] == "raytrace" and result["scenario"] in PAPER2:
        if result["detected"] < result["true_sources"]:
            out.append(f"{where}: {result['detected']} of {result['true_sources']} sources detected")
        if result["false_positives"]:
            out.append(f"{where}: {result['false_positives']} false positives")
    return out


def scenario_failures(results):
    """The Ray-tracing issue's bars over each scenario's seeds."""
    out = []
    groups = {}
    for r in results:
        groups.setdefault((r["scenario"], r["method"]), []).append(r)
    for (scenario, method), runs in groups.items():
        if method != "raytrace" or scenario not in PAPER2:
            continue
        rms = scoring.mean_std([r["rms_error_m"] for r in runs])[0]
        if rms is None or rms > RAY_BARS["rms_error_m"]:
            out.append(f"{scenario} raytrace: RMS error {rms} m > {RAY_BARS['rms_error_m']} (mean over {len(runs)} seeds)")
        for baseline in ("raytrace_plain", "triangulation"):
            other = groups.get((scenario, baseline))
            if not other:
                continue
            other_rms = scoring.mean_std([r["rms_error_m"] for r in other])[0]
            detected, other_detected = sum(r["detected"] for r in runs), sum(r["detected"] for r in other)
            false, other_false = sum(r["false_positives"] for r in runs), sum(r["false_positives"] for r in other)
            # Better in detection: more sources found, or as many with fewer false ones.
            better_detection = detected > other_detected or (detected == other_detected and false < other_false)
            if not (better_detection or (rms is not None and (other_rms is None or rms < other_rms))):
                out.append(f"{scenario} raytrace does not beat {baseline}: RMS {rms:.3f} vs {other_rms:.3f} m, "
                           f"{detected} vs {other_detected} detections, {false} vs {other_false} false positives")
    return out


def fmt(mean, std, digits):
    if mean is None:
        return "–"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def markdown(results, command):
    lines = ["# Accuracy", "", f"Produced by `{command}` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.",
             "Each row: mean ± std over seeds; errors in metres, levels in dB, directions in degrees.",
             "Direction error counts only sources whose front sector the robot observed.", "",
             "| scenario | method | seeds | detected | false pos. (top N) | false pos. (all) | mean error | RMS error | max error | level error | direction error |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    groups = {}
    for r in results:
        groups.setdefault((r["scenario"], r["method"]), []).append(r)
    for (scenario, method), runs in groups.items():
        def col(key, digits=3):
            return fmt(*scoring.mean_std([r[key] for r in runs]), digits)
        level = scoring.mean_std([s.get("level_error_db") for r in runs for s in r["sources"]])
        direction = scoring.mean_std([s.get("direction_error_deg") for r in runs for s in r["sources"]
                                      if s.get("front_observed")])
        lines.append(f"| {scenario} | {method} | {len(runs)} | {sum(r['detected'] for r in runs)}/"
                     f"{sum(r['true_sources'] for r in runs)} | {sum(r['false_positives_top_n'] for r in runs)} | "
                     f"{sum(r['false_positives'] for r in runs)} | {col('mean_error_m')} | {col('rms_error_m')} | "
                     f"{col('max_error_m')} | {fmt(*level, 1)} | {fmt(*direction, 0)} |")
    # What each run's mapping stood on (the same for every method of a run).
    lines += ["", "## Localisation and direction of arrival, per scenario", "",
              "What a mapping error can be traced to. Localisation: the particle filter's pose against the simulator's "
              "truth, RMS and max over the run. DoA: for every scan and every true source active within 5 m, the "
              "angle from the scan's nearest peak to the source's bearing (from the pose estimate); median, 90th "
              "percentile, and the share within 10°. Mean over seeds.", "",
              "| scenario | seeds | position RMS (max) | heading RMS (max) | DoA method | pairs | median | p90 | within 10° |",
              "|---|---|---|---|---|---|---|---|---|"]
    by_scenario = {}
    for r in results:
        by_scenario.setdefault(r["scenario"], {})[r["seed"]] = r
    for scenario, seeds in by_scenario.items():
        runs = list(seeds.values())
        locs = [r["localisation"] for r in runs if r.get("localisation")]
        def avg(values):
            values = [v for v in values if v is not None]
            return sum(values) / len(values) if values else None
        pos = f"{avg([l['rms_m'] for l in locs]):.3f} m ({max(l['max_m'] for l in locs):.3f})" if locs else "–"
        head = f"{avg([l['rms_deg'] for l in locs]):.2f}° ({max(l['max_deg'] for l in locs):.2f})" if locs else "–"
        methods = sorted({m for r in runs for m in (r.get("doa") or {})})
        for k, m in enumerate(methods or ["–"]):
            d = [r["doa"][m] for r in runs if m in (r.get("doa") or {})]
            cells = (f"{sum(x['pairs'] for x in d) // len(d)} | {avg([x['median_deg'] for x in d]):.1f}° | "
                     f"{avg([x['p90_deg'] for x in d]):.1f}° | {100 * avg([x['within_10deg'] for x in d]):.0f} %") if d else "– | – | – | –"
            lines.append(f"| {scenario if k == 0 else ''} | {len(runs) if k == 0 else ''} | {pos if k == 0 else ''} | "
                         f"{head if k == 0 else ''} | {m} | {cells} |")
    rays = [(k, runs) for k, runs in groups.items() if runs[0].get("ray_counts") and k[1] == "raytrace"]
    if rays:
        reasons = ["accepted", "wall_occlusion", "near_wall", "reflection", "off_wall_source", "occluded_source"]
        lines += ["", "## Which rays each layer removed (raytrace, mean per run)", "",
                  "Layer 1: wall_occlusion (CASE 1), near_wall (CASE 2), reflection (CASE 3); layer 2: off_wall_source; "
                  "layer 3: occluded_source. The renders (`renders/*-raytrace-*.png`) draw them in these colours.", "",
                  "| scenario | " + " | ".join(reasons) + " |", "|---|" + "---|" * len(reasons)]
        for (scenario, _), runs in rays:
            cells = [f"{sum(r['ray_counts'].get(k, 0) for r in runs) / len(runs):.0f}" for k in reasons]
            lines.append(f"| {scenario} | " + " | ".join(cells) + " |")
    lines += ["", "## Per source (like paper 1's Table II)", "",
              "| scenario | method | source | truth (x, y) | detected (x, y) | error | level error | direction (truth) |",
              "|---|---|---|---|---|---|---|---|"]
    for (scenario, method), runs in groups.items():
        for k, first in enumerate(runs[0]["sources"]):
            rows = [r["sources"][k] for r in runs if r["sources"][k]["detected"]]
            xs, ys = scoring.mean_std([s["x"] for s in rows]), scoring.mean_std([s["y"] for s in rows])
            pos = f"{xs[0]:.2f}, {ys[0]:.2f}" if rows else "missed"
            err = fmt(*scoring.mean_std([s["error_m"] for s in rows]), 3)
            lev = fmt(*scoring.mean_std([s.get("level_error_db") for s in rows]), 1)
            dirs = [s["direction_deg"] for s in rows if s.get("direction_deg") is not None]
            truth_dir = next(t["orientation_deg"] for t in json.load(open(harness.scenario_path(scenario)))["sources"]
                             if t["id"] == first["id"])
            d = ", ".join(f"{v:.0f}" for v in dirs) or "–"
            lines.append(f"| {scenario} | {method} | {first['id']} | {first['truth'][0]:.2f}, {first['truth'][1]:.2f} | "
                         f"{pos} | {err} | {lev} | {d} ({truth_dir}) |")
    return "\n".join(lines) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--build", default=os.path.join(harness.REPO, "build"), help="build folder (default: build)")
    parser.add_argument("--scenarios", default="paper1",
                        help="comma-separated scenario names or files, or a suite: paper1 (default), paper2, all")
    parser.add_argument("--methods", default=",".join(METHODS), help="comma-separated: " + ", ".join(METHODS))
    parser.add_argument("--seeds", type=int, default=3, help="seeds per scenario: the scenario's seed, +1, ... (default 3)")
    parser.add_argument("--jobs", type=int, default=2, help="runs at once (default 2)")
    parser.add_argument("--out", default="accuracy-report",
                        help="report folder (default: ./accuracy-report; make report writes the committed report/)")
    parser.add_argument("--check", action="store_true", help="exit 1 when a run misses a bar")
    args = parser.parse_args()
    if args.seeds < 1 or args.seeds > 100:
        parser.error(f"--seeds: expected 1..100, got {args.seeds}")
    if args.jobs < 1 or args.jobs > 64:
        parser.error(f"--jobs: expected 1..64, got {args.jobs}")
    methods = args.methods.split(",")
    for m in methods:
        if m not in METHODS:
            parser.error(f"--methods: unknown method \"{m}\" (expected {', '.join(METHODS)})")
    runs = []
    names = [n for part in args.scenarios.split(",") for n in SUITES.get(part, [part])]
    for name in names:
        path = harness.scenario_path(name)
        if not os.path.isfile(path):
            parser.error(f"--scenarios: no scenario \"{name}\" ({path})")
        with open(path) as f:
            seed0 = json.load(f).get("seed", 1)
        runs += [(name, seed0 + k) for k in range(args.seeds)]
    harness.binary(args.build, "sonomap-agent")  # built, or one clear line before anything is written
    os.makedirs(os.path.join(args.out, "renders"), exist_ok=True)
    results = []
    print(f"{len(runs)} runs of {', '.join(methods)}, {args.jobs} at a time; each simulates its world and streams it "
          f"to a fresh server (about a minute); writing {args.out}", flush=True)
    started = time.monotonic()
    with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
        futures = {pool.submit(run_one, args.build, *run, methods): run for run in runs}
        pending, n = set(futures), 0
        while pending:
            # Progress every 20 s while runs are going, not silence for minutes.
            done, pending = concurrent.futures.wait(pending, timeout=20, return_when=concurrent.futures.FIRST_COMPLETED)
            if not done:
                print(f"  ... {n}/{len(runs)} done, {time.monotonic() - started:.0f} s", flush=True)
            for future in done:
                n += 1
                for result, png in future.result():
                    results.append(result)
                    name = f"{result['scenario']}-{result['method']}-seed{result['seed']}.png"
                    if png:
                        with open(os.path.join(args.out, "renders", name), "wb") as f:
                            f.write(png)
                    error = result["mean_error_m"]
                    print(f"[{n}/{len(runs)}] {result['scenario']} seed {result['seed']} {result['method']}: "
                          f"{result['detected']}/{result['true_sources']} detected, {result['false_positives']} false, "
                          f"mean error {error if error is None else round(error, 3)} m ({result['wall_s']:.0f} s)", flush=True)
    order = {(name, seed, m): k for k, (name, seed, m) in
             enumerate((name, seed, m) for name, seed in runs for m in methods)}
    results.sort(key=lambda r: order[(r["scenario"], r["seed"], r["method"])])
    command = "tests/accuracy/run_accuracy.py " + " ".join(sys.argv[1:])
    report = markdown(results, command.strip())
    with open(os.path.join(args.out, "accuracy.md"), "w") as f:
        f.write(report)
    with open(os.path.join(args.out, "accuracy.json"), "w") as f:
        json.dump({"command": command, "bars": BARS, "ray_bars": RAY_BARS, "runs": results}, f, indent=1)
    print(report)
    problems = [p for r in results for p in failures(r)] + scenario_failures(results)
    for p in problems:
        print("below the bar:", p, file=sys.stderr)
    if args.check and problems:
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
