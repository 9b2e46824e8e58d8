"""Runs the real pipeline for the accuracy runner and its tests: a
sonomap-server on a fresh database (loopback, a free port) and simulated
agents streaming to it. Standard library only."""

import json
import os
import re
import subprocess
import threading
import time
import urllib.error
import urllib.request

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCENARIOS = os.path.join(REPO, "robot_agent", "scenarios")


def binary(build_dir, name):
    path = os.path.join(build_dir, "bin", name)
    if not os.access(path, os.X_OK):
        raise SystemExit(f"{path}: not built (run `make build`, or give --build DIR)")
    return path


class Server:
    """A sonomap-server process on its own database; stopped on exit."""

    def __init__(self, build_dir, db_path, extra_args=(), port=0):
        self.process = subprocess.Popen(
            [binary(build_dir, "sonomap-server"), "--db", db_path, "--listen", f"127.0.0.1:{port}", *extra_args],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        deadline = time.monotonic() + 30
        self.log = []
        while time.monotonic() < deadline:
            line = self.process.stdout.readline()
            if not line:
                raise RuntimeError("sonomap-server exited at start:\n" + "".join(self.log))
            self.log.append(line)
            match = re.search(r"listening on https?://127\.0\.0\.1:(\d+)", line)
            if match:
                self.port = int(match.group(1))
                # Keep reading its output, so that a full pipe never stalls it.
                threading.Thread(target=lambda: self.log.extend(self.process.stdout), daemon=True).start()
                return
        raise RuntimeError("sonomap-server did not start listening in 30 s")

    @property
    def ws_url(self):
        return f"ws://127.0.0.1:{self.port}"

    def request(self, path, method="GET", body=None, token=None):
        """(status, body bytes, content type) of one request."""
        headers = {"Authorization": "Bearer " + token} if token else {}
        req = urllib.request.Request(f"http://127.0.0.1:{self.port}{path}", data=body, method=method, headers=headers)
        try:
            with urllib.request.urlopen(req, timeout=60) as reply:
                return reply.status, reply.read(), reply.headers.get("Content-Type", "")
        except urllib.error.HTTPError as e:
            return e.code, e.read(), e.headers.get("Content-Type", "")

    def get_json(self, path, token=None):
        status, body, _ = self.request(path, token=token)
        if status != 200:
            raise RuntimeError(f"GET {path}: {status} {body[:300]!r}")
        return json.loads(body)

    def kill(self):
        """SIGKILL, as a crash would."""
        self.process.kill()
        self.process.wait()

    def stop(self):
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def start_agent(build_dir, server, scenario, site, robot, spool, seed=None, duration=None, extra=()):
    """Starts a simulated agent streaming to `server`; returns the Popen."""
    args = [binary(build_dir, "sonomap-agent"), "simulate", "--quiet", "--scenario", scenario,
            "--server", server.ws_url, "--site", site, "--robot", robot, "--spool", spool, *extra]
    if seed is not None:
        args += ["--seed", str(seed)]
    if duration is not None:
        args += ["--duration", str(duration)]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def finish_agent(process, timeout_s=900):
    """Waits for an agent; raises with its output when it failed."""
    out, _ = process.communicate(timeout=timeout_s)
    if process.returncode != 0:
        raise RuntimeError(f"agent exited {process.returncode}:\n{out}")
    return out


def run_agent(build_dir, server, scenario, site, robot, spool, **kwargs):
    return finish_agent(start_agent(build_dir, server, scenario, site, robot, spool, **kwargs))


def free_port():
    """A loopback port free now (for a server that must come back on it)."""
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(predicate, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise RuntimeError(f"timed out after {timeout_s} s waiting for {what}")


def scenario_path(name):
    return name if os.sep in name else os.path.join(SCENARIOS, name if name.endswith(".json") else name + ".json")
