#!/usr/bin/env python3
"""The server's database volume fills up, in real containers: the server's
volume is a tmpfs of 2 MB on the host, an agent in its own container streams
a minute of frames (about 7 MB) to it. While the disk is full the server says
so (its log, and /api/v1/health answers storage_failing), refuses the
frames it cannot store, and the agent keeps them in its spool and retries.
Then the tmpfs is grown, as an operator would free space: ingest resumes by
itself, every frame the agent made is stored once, the live map equals a
rebuild from the stored frames, and after the server stops, SQLite's
integrity check passes on the file. Standard library only.

  tests/containers/disk_full_test.py [--build build]

Exits 77 (skipped) with one line when Podman cannot run here, or a tmpfs
cannot be mounted (not root).
"""

import json
import os
import re
import sqlite3
import subprocess
import sys
import tempfile
import time
import urllib.error

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fleet_test  # noqa: E402  (its podman, logs, get, check and wait helpers)
from fleet_test import check, get, podman, wait  # noqa: E402

REPO = fleet_test.REPO
TOKENS = {"r1": "full-agent-r1-0123456789abcdef", "admin": "full-admin-0123456789abcdef"}
IMAGE_UID = 10001  # the image's sonomap user (deploy/Containerfile)


def health(port):
    try:
        return json.loads(get(port, "/api/v1/health", token="")[1])
    except urllib.error.HTTPError as e:
        return json.loads(e.read())


def main():
    args = fleet_test.arguments(__doc__)
    if isinstance(args, int):
        return args
    tmp = tempfile.mkdtemp(prefix="sonomap-full-")
    data = os.path.join(tmp, "data")
    os.makedirs(data)
    mount = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m,mode=0755", "tmpfs", data], capture_output=True, text=True)
    if mount.returncode != 0:
        print(f"SKIP: cannot mount a tmpfs for the database volume: {mount.stderr.strip()}")
        return 77
    started = time.monotonic()
    tag = f"sonomap-full-{os.getpid()}"
    net, server, agent, spool = f"{tag}-net", f"{tag}-server", f"{tag}-r1", f"{tag}-spool"
    try:
        os.chown(data, IMAGE_UID, IMAGE_UID)
        fleet_test.build_image()
        auth = os.path.join(tmp, "auth")
        with open(auth, "w") as f:
            f.write(f"{TOKENS['r1']} agent r1\n{TOKENS['admin']} admin\n")
        os.chmod(auth, 0o644)
        os.chmod(tmp, 0o755)
        podman("network", "create", net)
        podman("volume", "create", spool)
        port = fleet_test.free_port()
        podman("run", "-d", "--name", server, "--network", net, "--network-alias", "server", "-p", f"127.0.0.1:{port}:8080",
               "-v", f"{data}:/var/lib/sonomap", "-v", f"{auth}:/etc/sonomap/auth:ro", fleet_test.IMAGE)
        wait("the server's health", lambda: health(port)["status"] == "ok", 60)
        podman("run", "-d", "--name", agent, "--network", net, "-v", f"{spool}:/var/lib/sonomap",
               "-e", f"SONOMAP_TOKEN={TOKENS['r1']}", fleet_test.IMAGE, "agent", "simulate", "--scenario",
               "/usr/share/sonomap/scenarios/room-1src.json", "--duration", "60", "--server", "ws://server:8080",
               "--site", "full", "--robot", "r1", "--spool", "/var/lib/sonomap/spool.db")

        wait("the disk to fill", lambda: health(port)["status"] == "storage_failing", 120)
        said = health(port)
        server_log = fleet_test.logs(server)
        check("database or disk is full" in server_log,
              f"the server says why: {[l for l in server_log.splitlines() if 'full' in l][:1]}")
        check(said["status"] == "storage_failing" and "disk is full" in said["detail"], f"/api/v1/health answers {said}")
        time.sleep(4)
        agent_log = fleet_test.logs(agent)
        spooled = re.findall(r"(\d+) frames spooled", agent_log)
        running = podman("inspect", "-f", "{{.State.Running}}", agent) == "true"
        check(running and spooled, f"the agent keeps its frames and retries ({spooled[-1] if spooled else '?'} spooled, running: {running})")
        stored_while_full = sum(s["frame_count"] for s in json.loads(get(port, "/api/v1/sites/full/sessions", TOKENS["admin"])[1]))

        # Space again: ingest resumes with no restart of anything.
        subprocess.run(["mount", "-o", "remount,size=64m", data], check=True)
        rc = int(podman("wait", agent, timeout=300) or 1)
        made = re.findall(r"(\d+) frames from", fleet_test.logs(agent))
        sent = int(made[-1]) if made else None
        check(rc == 0 and sent, f"with space again the agent finishes by itself: exit {rc}, {sent} frames")
        wait("the server's health again", lambda: health(port)["status"] == "ok", 60)
        check(True, "/api/v1/health answers ok again")
        sessions = json.loads(get(port, "/api/v1/sites/full/sessions", TOKENS["admin"])[1])
        check(len(sessions) == 1 and sessions[0]["frame_count"] == sent and sessions[0]["status"] == "closed",
              f"every frame is stored once: sent {sent}, stored {[s['frame_count'] for s in sessions]} "
              f"({stored_while_full} before the disk had room again)")
        # The map made live through the fault equals one made again from the stored frames.
        before = {m: get(port, f"/api/v1/sites/full/sources?method={m}", TOKENS["admin"])[1] for m in ("intensity", "raytrace")}
        _, job = get(port, "/api/v1/sites/full/rebuild", TOKENS["admin"], method="POST", body=b"{}")
        job_id = json.loads(job)["id"]
        wait("the rebuild", lambda: json.loads(get(port, f"/api/v1/jobs/{job_id}", TOKENS["admin"])[1])["state"] == "done", 300)
        after = {m: get(port, f"/api/v1/sites/full/sources?method={m}", TOKENS["admin"])[1] for m in ("intensity", "raytrace")}
        check(before == after and json.loads(after["intensity"]),
              f"the live map equals a rebuild from the stored frames ({len(json.loads(after['intensity']))} intensity, "
              f"{len(json.loads(after['raytrace']))} raytrace sources)")
        podman("stop", "-t", "30", server)
        db = sqlite3.connect(os.path.join(data, "sonomap.db"))
        integrity = db.execute("PRAGMA integrity_check").fetchone()[0]
        frames = db.execute("SELECT COUNT(*) FROM frames").fetchone()[0]
        db.close()
        check(integrity == "ok" and frames == sent, f"PRAGMA integrity_check: {integrity}; {frames} frames in the file")
    except Exception:
        fleet_test.print_logs([server, agent])
        raise
    finally:
        fleet_test.remove((agent, server), [spool], [net])
        subprocess.run(["umount", data], capture_output=True)
    print(f"disk-full test: {time.monotonic() - started:.0f} s in all")
    return fleet_test.result()


if __name__ == "__main__":
    sys.exit(main())
