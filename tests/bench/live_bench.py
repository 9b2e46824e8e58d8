#!/usr/bin/env python3
"""The agent live on 16 channels at 48 kHz: CPU per second of audio and peak
memory, through the real ALSA capture path, beside a replay of the same audio.

No sound card here: ALSA's file plugin plays a simulated recording's samples
into the capture stream (as tests/integration/live_capture_test.cpp does), so
the figures are the agent's own work (capture, DoA with SRP and MUSIC, frames)
without a device's waits. The file plugin is not paced, so the latency from
capture to the server's acknowledgement is measured on a paced source
instead: the ROS node on a real roscore, fed a recording's messages at their
rates, each audio block published once its last sample is in, streaming to
a real server (tests/ros/ros_node_test.py): from a frame's last sample to
the server's acknowledgement of it.

Usage: live_bench.py [--build DIR] [--seconds S] [--runs N]
"""
import argparse
import array
import os
import shutil
import struct
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FULL_SCALE_PA = 19.95


def run(cmd, env=None):
    """Runs cmd; returns (its output, CPU seconds, peak RSS in MB)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        sys.exit(f"live_bench: {' '.join(cmd)} failed ({proc.returncode}):\n{out}")
    return out, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024


def wav_float32_to_full_scale_raw(wav_path, raw_path):
    """A recording's float32 WAV (pascals) as raw interleaved float32 at full
    scale, a block at a time: this process stays small, since a child's peak
    RSS (ru_maxrss) counts the copy of its parent it was forked from."""
    with open(wav_path, "rb") as f, open(raw_path, "wb") as out:
        f.seek(12)
        while True:
            head = f.read(8)
            if len(head) < 8:
                sys.exit(f"live_bench: {wav_path}: no data chunk")
            chunk, size = head[:4], struct.unpack("<I", head[4:])[0]
            if chunk != b"data":
                f.seek(size + (size & 1), os.SEEK_CUR)
                continue
            left = size
            while left > 0:
                block = array.array("f")
                block.frombytes(f.read(min(left, 1 << 20)))
                left -= len(block) * 4
                out.write(array.array("f", (v / FULL_SCALE_PA for v in block)).tobytes())
            return


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", default=os.path.join(REPO, "build"))
    parser.add_argument("--seconds", type=float, default=20, help="seconds of audio (default 20)")
    parser.add_argument("--runs", type=int, default=3, help="runs of each, the best kept (default 3)")
    args = parser.parse_args()
    agent = os.path.join(args.build, "bin", "sonomap-agent")
    work = tempfile.mkdtemp(prefix="sonomap-live-bench-")
    try:
        rec = os.path.join(work, "rec")
        run([agent, "record", "--quiet", "--seed", "1", "--duration", str(args.seconds),
             "--scenario", os.path.join(REPO, "robot_agent/scenarios/room-1src.json"), "--out", rec])
        raw = os.path.join(work, "in.raw")
        wav_float32_to_full_scale_raw(os.path.join(rec, "audio.wav"), raw)
        conf = os.path.join(work, "alsa.conf")
        with open(conf, "w") as f:
            f.write("</usr/share/alsa/alsa.conf>\n"
                    f'pcm.sonomap_bench {{ type file slave.pcm "null" file "/dev/null" infile "{raw}" format "raw" }}\n')
        env = dict(os.environ, ALSA_CONFIG_PATH=conf)
        array = os.path.join(REPO, "robot_agent/arrays/scenario-16-circle.json")
        live_cmd = [agent, "live", "--quiet", "--audio", "alsa:sonomap_bench", "--array", array,
                    "--map", os.path.join(rec, "map.yaml"), "--duration", str(args.seconds),
                    "--out", os.path.join(work, "live.frames")]
        replay_cmd = [agent, "replay", "--quiet", "--recording", rec, "--out", os.path.join(work, "replay.frames")]
        rows = []
        for name, cmd, cmd_env in (("live (ALSA file plugin)", live_cmd, env), ("replay (the same audio)", replay_cmd, None)):
            best = None
            for _ in range(args.runs):
                out, cpu, rss = run(cmd, cmd_env)
                if best is None or cpu < best[1]:
                    best = (out, cpu, rss)
            doa = next((l for l in best[0].splitlines() if l.startswith("CPU: DoA")), "")
            rows.append((name, best[1], best[2], doa))
    finally:
        shutil.rmtree(work, ignore_errors=True)

    print(f"sonomap-agent on {args.seconds:g} s of 16 channels at 48 kHz, SRP and MUSIC "
          f"(best of {args.runs}; the whole process: start, capture or read, DoA, frames, file)")
    print(f"{'run':<26} {'CPU s':>7} {'ms CPU per s audio':>19} {'peak RSS MB':>12}")
    for name, cpu, rss, _ in rows:
        print(f"{name:<26} {cpu:7.2f} {1000 * cpu / args.seconds:19.1f} {rss:12.1f}")
    print(f"live / replay CPU: {rows[0][1] / rows[1][1]:.2f}  (same run; the target: live costs no more than replay, "
          "and under 0.25 s of CPU per second of audio, a quarter of one core)")
    for name, _, _, doa in rows:
        print(f"  {name}: {doa}")
    ros = subprocess.run(["/usr/bin/python3", os.path.join(REPO, "tests/ros/ros_node_test.py"), args.build],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO)
    latency = next((l for l in ros.stdout.splitlines() if l.startswith("capture to acknowledgement")), None)
    if ros.returncode != 0 or latency is None:
        sys.exit("live_bench: the ROS run failed:\n" + ros.stdout[-3000:])
    print(f"paced (the ROS node, 12 s at real time, to a server on loopback): {latency}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
