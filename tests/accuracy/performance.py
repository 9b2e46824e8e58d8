"""The report's performance section: runs the benchmarks and the viewer's
browser test, one after the other (never beside each other: the machine is
shared), and gives each figure with the command that produced it. Standard
library only.

  tests/accuracy/performance.py [--build build] [--out report]

writes OUT/performance.md and .json, and the same section at the end of
OUT/accuracy.md when there is one (make report runs the accuracy runner first).
"""

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import harness  # noqa: E402


def run(command, timeout_s=1800):
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s, cwd=harness.REPO)
    if done.returncode != 0:
        raise RuntimeError(f"{shlex.join(command)} failed ({done.returncode}):\n{done.stdout[-2000:]}{done.stderr[-2000:]}")
    return done.stdout


def google_benchmark(build, name, pattern):
    """(command, {benchmark name: its JSON entry}); the JSON goes to a file
    because some benches print a table of their own on stdout."""
    with tempfile.NamedTemporaryFile(suffix=".json") as out:
        command = [os.path.join(build, "bin", name), f"--benchmark_filter={pattern}",
                   f"--benchmark_out={out.name}", "--benchmark_out_format=json"]
        stdout = run(command)
        entries = {b["name"]: b for b in json.load(open(out.name))["benchmarks"]}
    shown = [os.path.relpath(command[0], harness.REPO), command[1]]
    return shlex.join(shown), entries, stdout


def first(entries, prefix):
    return next(v for k, v in entries.items() if k.startswith(prefix))


def collect(build, out_dir):
    """Every figure as (section, what, value, command)."""
    rows = []
    cmd, b, _ = google_benchmark(build, "sonomap-bench-sim", "BM_Corridor3srcFull")
    rows.append(("simulator", "corridor-3src, 16 mics, image sources order 2, two lasers",
                 f"{first(b, 'BM_Corridor3srcFull')['x_realtime']:.1f}x real time", cmd))
    cmd, b, _ = google_benchmark(build, "sonomap-bench-doa", "BM_(Srp|SrpPhat|Music)/10$")
    for name, label in (("BM_Srp/10", "SRP"), ("BM_SrpPhat/10", "SRP-PHAT"), ("BM_Music/10", "MUSIC")):
        e = b[name]
        rows.append(("direction of arrival", f"{label}, 16 mics, 360 azimuths, one scan of 10 STFT frames",
                     f"{e['x_realtime']:.0f}x real time ({e['real_time']:.1f} {e['time_unit']} a scan)", cmd))
    cmd, b, table = google_benchmark(build, "sonomap-bench-localization", "BM_ParticleFilterOneSecond/500")
    e = first(b, "BM_ParticleFilterOneSecond/500")
    rows.append(("localisation", "particle filter, 500 particles, one second of odometry and lasers",
                 f"{e['real_time']:.1f} {e['time_unit']} per second of data", cmd))
    accuracy = [line for line in table.splitlines() if line.startswith(("scenario", "corridor", "room"))]
    cmd, b, _ = google_benchmark(build, "sonomap-bench-mapping",
                                 "BM_(IntensityFramePeaks|RaytraceScan|RaytracePlainScan|TriangulationScan|RaytraceEndOfTenMinutes)")
    for prefix, label in (("BM_IntensityFramePeaks", "intensity engine, a frame"),
                          ("BM_RaytraceScan", "ray tracing (three layers), a scan"),
                          ("BM_RaytracePlainScan", "conventional ray tracing, a scan"),
                          ("BM_TriangulationScan", "triangulation, a scan"),
                          ("BM_RaytraceEndOfTenMinutes", "ray tracing at a 10-minute session's end (layer 3, sources)")):
        e = first(b, prefix)
        rows.append(("mapping", label, f"{e['real_time']:.1f} {e['time_unit']}", cmd))
    command = [os.path.join(build, "bin", "sonomap-bench-ingest"), "8", "1", "10", "50", "200"]
    ingest = run(command)
    cmd = shlex.join([os.path.relpath(command[0], harness.REPO), *command[1:]])
    header = None
    for line in ingest.splitlines():
        words = line.split()
        if words[:1] == ["robots"]:
            header = words
        elif header and words and words[0].isdigit() and len(words) == len(header):
            v = dict(zip(header, words))
            rows.append(("ingest", f"{v['robots']} robots at 10 Hz, over loopback",
                         f"{v['durable/s']} durable frames/s, ack p50 {v['p50_ms']} ms, p99 {v['p99_ms']} ms", cmd))
    viewer_out = os.path.join(out_dir, "viewer")
    command = ["node", "tests/browser/viewer_test.mjs", "--build", build, "--out", viewer_out]
    run(command)
    figures = json.load(open(os.path.join(viewer_out, "viewer-figures.json")))
    cmd = shlex.join(["node", "tests/browser/viewer_test.mjs", "--build", os.path.relpath(build, harness.REPO)])
    lat = figures["latency_three_robots_ms"]
    rows.append(("viewer", "ingest to updated pixels, three robots, 20 m x 20 m at 5 cm",
                 f"p50 {lat['p50']:.0f} ms, p95 {lat['p95']:.0f} ms ({lat['deltas']} deltas)", cmd))
    rows.append(("viewer", "first load of that site, full map", f"{figures['initial_load_ms']:.0f} ms", cmd))
    return rows, accuracy, ingest


def markdown(rows, localisation_table, ingest_table):
    lines = ["## Performance", "",
             "On the machine that made the report (its cores are shared, so compare ratios within one report). "
             "Each figure with the command that produced it.", "",
             "| part | measure | value | command |", "|---|---|---|---|"]
    for section, what, value, command in rows:
        lines.append(f"| {section} | {what} | {value} | `{command}` |")
    lines += ["", "Localisation accuracy (`build/bin/sonomap-bench-localization`, its table):", "", "```",
              *localisation_table, "```", "", "Ingest (`build/bin/sonomap-bench-ingest 8 1 10 50 200`, its table):", "",
              "```", *[l for l in ingest_table.splitlines() if l.strip()], "```"]
    return "\n".join(lines) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", default=os.path.join(harness.REPO, "build"))
    parser.add_argument("--out", default=os.path.join(harness.REPO, "report"))
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    rows, loc, ingest = collect(os.path.abspath(args.build), args.out)
    text = markdown(rows, loc, ingest)
    with open(os.path.join(args.out, "performance.md"), "w") as f:
        f.write(text)
    with open(os.path.join(args.out, "performance.json"), "w") as f:
        json.dump([dict(zip(("part", "measure", "value", "command"), r)) for r in rows], f, indent=1)
    # The same section at the end of the accuracy report, replacing an older one.
    report = os.path.join(args.out, "accuracy.md")
    if os.path.isfile(report):
        with open(report) as f:
            body = f.read()
        body = body.split("\n## Performance\n")[0].rstrip("\n") + "\n\n"
        with open(report, "w") as f:
            f.write(body + text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
