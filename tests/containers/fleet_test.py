#!/usr/bin/env python3
"""The fleet in real containers (Podman): the server's container and three
agents, each in its own container on a container network, talking over real
addresses, streaming three scenarios of one room to one site with auth on.
Faults while they stream: one agent's link gets latency and loss (tc netem,
where the kernel has it), another's network is cut for 10 s, the server
is killed (SIGKILL) twice and started again on its volume, and an agent's
container is killed and started again on its spool volume. Then,
from the host over the published port: every session closed with every
frame its agent made stored (nothing lost, nothing twice), and the live map
equal to a rebuild from the stored frames (what an undisturbed run of the
same frames gives). Standard library only.

  tests/containers/fleet_test.py [--build build]

Exits 77 (skipped) with one line when Podman cannot run here; the set-up is
deploy/containers-setup.sh (idempotent; it makes the base image once).
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
IMAGE = "localhost/sonomap:test"
TOKENS = {"r1": "fleet-agent-r1-0123456789abcdef", "r2": "fleet-agent-r2-0123456789abcdef",
          "r3": "fleet-agent-r3-0123456789abcdef", "admin": "fleet-admin-0123456789abcdef"}
# Two scenarios of one room with the same walls and source bodies (a site is
# one prior map), the third robot on the first with another seed.
AGENTS = {"r1": ("room7x4-onwall-2src", None), "r2": ("room7x4-mixed", None), "r3": ("room7x4-onwall-2src", 7)}
failures = []


def check(ok, message):
    print(("ok   " if ok else "FAIL ") + message, flush=True)
    if not ok:
        failures.append(message)


def podman(*args, check_rc=True, timeout=900):
    done = subprocess.run(["podman", *args], capture_output=True, text=True, timeout=timeout)
    if check_rc and done.returncode != 0:
        raise RuntimeError(f"podman {' '.join(args)}: {done.returncode}: {done.stderr.strip()[-800:]}")
    return done.stdout.strip()


def logs(name):
    """A container's stdout and stderr (podman logs gives them on its own two)."""
    done = subprocess.run(["podman", "logs", name], capture_output=True, text=True, timeout=60)
    return done.stdout + done.stderr


def get(port, path, token=TOKENS["admin"], method="GET", body=None, timeout=10):
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}", method=method, data=body,
                                 headers={"Authorization": f"Bearer {token}"})
    with urllib.request.urlopen(req, timeout=timeout) as r:
        return r.status, r.read()


def wait(what, predicate, timeout_s, every_s=0.5):
    until = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < until:
        try:
            if predicate():
                return True
        except Exception as e:  # noqa: BLE001 - any failure is "not yet"
            last = e
        time.sleep(every_s)
    raise RuntimeError(f"timed out after {timeout_s} s waiting for {what} (last: {last})")


def podman_missing():
    """Why Podman cannot run here (the set-up's last line), or None once it is set up."""
    setup = subprocess.run(["bash", os.path.join(REPO, "deploy", "containers-setup.sh")], capture_output=True, text=True)
    if setup.returncode == 0:
        return None
    return setup.stdout.strip().splitlines()[-1] if setup.stdout.strip() else setup.stderr.strip()[-300:]


def arguments(doc, add=None):
    """A container test's command line (--build, and what `add` adds to the
    parser), or the exit code it must stop with: 1 for a --build the image
    does not take its binaries from, 77 (skipped, with one line) when Podman
    cannot run here."""
    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    parser.add_argument("--build", default=os.path.join(REPO, "build"))
    if add:
        add(parser)
    args = parser.parse_args()
    name = os.path.basename(sys.argv[0]).removesuffix(".py")
    if os.path.realpath(args.build) != os.path.realpath(os.path.join(REPO, "build")):
        print(f"{name}: the image takes its binaries from {REPO}/build (deploy/Containerfile, --target "
              f"runtime-prebuilt); got --build {args.build}")
        return 1
    if (missing := podman_missing()):
        print(f"SKIP: {missing}")
        return 77
    return args


def remove(containers=(), volumes=(), networks=()):
    """Removes what a test made, whatever state it is in."""
    for name in containers:
        podman("rm", "-f", name, check_rc=False)
    for name in volumes:
        podman("volume", "rm", "-f", name, check_rc=False)
    for name in networks:
        podman("network", "rm", "-f", name, check_rc=False)


def build_image(tag=IMAGE):
    """The image from this host's build (--target runtime-prebuilt); the layers are cached between runs."""
    podman("build", "-q", "--format", "docker", "-f", "deploy/Containerfile", "--build-arg", "BASE=localhost/debian:bookworm",
           "--target", "runtime-prebuilt", "-t", tag, REPO, timeout=1800)


def print_logs(names):
    """What the containers said, for whoever reads a failure."""
    for name in names:
        print(f"--- podman logs {name} (last lines)")
        print("\n".join(logs(name).splitlines()[-8:]))


def result():
    """The exit code: 1 when a check failed."""
    if failures:
        print(f"{len(failures)} check(s) failed")
        return 1
    return 0


def healthy(port):
    status, _ = get(port, "/api/v1/health", token="")
    return status == 200


def main():
    args = arguments(__doc__)
    if isinstance(args, int):
        return args
    started = time.monotonic()
    build_image()
    print(f"image built in {time.monotonic() - started:.0f} s (cached layers reused)", flush=True)

    tag = f"sonomap-fleet-{os.getpid()}"
    net, server = f"{tag}-net", f"{tag}-server"
    agents = {r: f"{tag}-{r}" for r in AGENTS}
    volumes = [f"{tag}-data"] + [f"{tag}-spool-{r}" for r in AGENTS]
    tmp = tempfile.mkdtemp(prefix="sonomap-fleet-")
    auth = os.path.join(tmp, "auth")
    with open(auth, "w") as f:
        for robot in AGENTS:
            f.write(f"{TOKENS[robot]} agent {robot}\n")
        f.write(f"{TOKENS['admin']} admin\n")
    os.chmod(auth, 0o644)
    os.chmod(tmp, 0o755)
    try:
        podman("network", "create", net)
        for v in volumes:
            podman("volume", "create", v)
        # Published on a free loopback port of the host.
        port = free_port()
        server_args = ["run", "-d", "--name", server, "--network", net, "--network-alias", "server",
                       "-p", f"127.0.0.1:{port}:8080", "-v", f"{volumes[0]}:/var/lib/sonomap",
                       "-v", f"{auth}:/etc/sonomap/auth:ro", "-e", "SONOMAP_LOG_FORMAT=json", IMAGE]
        podman(*server_args)
        wait("the server's health", lambda: healthy(port), 60)
        check(True, f"the server's container answers /api/v1/health on 127.0.0.1:{port} without a token")
        try:
            get(port, "/api/v1/sites", token="")
            check(False, "without a token the API is refused")
        except urllib.error.HTTPError as e:
            check(e.code == 401, f"without a token the API is refused ({e.code})")
        for robot, (scenario, seed) in AGENTS.items():
            podman("run", "-d", "--name", agents[robot], "--network", net, "-v", f"{volumes[1 + list(AGENTS).index(robot)]}:/var/lib/sonomap",
                   "-e", f"SONOMAP_TOKEN={TOKENS[robot]}", IMAGE, "agent", "simulate", "--scenario",
                   f"/usr/share/sonomap/scenarios/{scenario}.json", "--server", "ws://server:8080", "--site", "room",
                   "--robot", robot, "--realtime", "--spool", "/var/lib/sonomap/spool.db", *(["--seed", str(seed)] if seed else []))
        wait("three sessions", lambda: len(json.loads(get(port, "/api/v1/sites/room/sessions")[1])) == 3, 60)
        check(True, "three agents in their own containers reach the server by its name on the network")

        # r3's link gets latency and loss (tc netem in its container's network
        # namespace, from the host) where the kernel has netem.
        pid = podman("inspect", "-f", "{{.State.Pid}}", agents["r3"])
        netem = subprocess.run(["nsenter", "-t", pid, "-n", "tc", "qdisc", "add", "dev", "eth0", "root", "netem",
                                "delay", "60ms", "20ms", "loss", "3%"], capture_output=True, text=True)
        if netem.returncode == 0:
            check(True, "r3's link: 60 ± 20 ms of latency and 3 % loss (tc netem) for the rest of its session")
        else:
            print(f"skip latency and loss: tc netem: {netem.stderr.strip() or netem.returncode} (this kernel has no netem)",
                  flush=True)
        time.sleep(5)
        podman("network", "disconnect", net, agents["r1"])
        time.sleep(10)
        podman("network", "connect", net, agents["r1"])
        check(True, "r1's network cut for 10 s mid-session, then restored")
        for k in range(2):
            time.sleep(6)
            podman("kill", "-s", "KILL", server)
            podman("wait", server, check_rc=False, timeout=30)
            time.sleep(2)
            podman("start", server)
            wait("the server again", lambda: healthy(port), 60)
            check(True, f"the server's container killed with SIGKILL and started again on its volume ({k + 1} of 2)")

        # An agent's container killed and started again: it resumes its session from its spool volume.
        podman("kill", "-s", "KILL", agents["r2"])
        podman("wait", agents["r2"], check_rc=False, timeout=30)
        podman("start", agents["r2"])
        check(True, "r2's container killed with SIGKILL and started again on its spool volume")

        sent = {}
        for robot, name in agents.items():
            rc = int(podman("wait", name, timeout=240) or 1)
            found = re.findall(r"(\d+) frames from", logs(name))  # the last run's, after a restart
            m = found[-1] if found else None
            sent[robot] = int(m) if m else None
            check(rc == 0 and m, f"agent {robot} streamed its scenario and exited {rc} ({sent[robot]} frames)")
        def all_closed():
            return all(s["status"] == "closed" for s in json.loads(get(port, "/api/v1/sites/room/sessions")[1]))
        wait("every session closed", all_closed, 60)
        sessions = json.loads(get(port, "/api/v1/sites/room/sessions")[1])
        stored = {s["robot"]: s["frame_count"] for s in sessions}
        check(stored == sent, f"every frame sent is stored once: sent {sent}, stored {stored}")

        before = get(port, "/api/v1/sites/room/sources?method=raytrace")[1]
        intensity_before = get(port, "/api/v1/sites/room/sources?method=intensity")[1]
        _, job = get(port, "/api/v1/sites/room/rebuild", method="POST", body=b"{}")
        job_id = json.loads(job)["id"]
        wait("the rebuild", lambda: json.loads(get(port, f"/api/v1/jobs/{job_id}")[1])["state"] == "done", 300)
        after = get(port, "/api/v1/sites/room/sources?method=raytrace")[1]
        intensity_after = get(port, "/api/v1/sites/room/sources?method=intensity")[1]
        check(before == after and intensity_before == intensity_after and len(json.loads(after)) > 0,
              f"the live map after the faults equals a rebuild from the stored frames ({len(json.loads(after))} raytrace, "
              f"{len(json.loads(intensity_after))} intensity sources)")
        events = [json.loads(l) for l in logs(server).splitlines() if l.startswith("{")]
        check(any(e.get("event") == "listening" for e in events), f"the server logs JSON events ({len(events)} lines)")
    except Exception:
        print_logs([server, *agents.values()])
        raise
    finally:
        remove([*agents.values(), server], volumes, [net])
    print(f"fleet test: {time.monotonic() - started:.0f} s in all")
    return result()


def free_port():
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


if __name__ == "__main__":
    sys.exit(main())
