#!/usr/bin/env python3
"""The shipped manifests, run for real with this build's image (tagged
localhost/sonomap:latest, as they name it):

- deploy/compose.yaml with podman-compose: the server and three agents.
  Every session closes with all its frames, and the viewer's page is
  served.
- deploy/kube.yaml with podman kube play: the server answers its health
  probe without a token, refuses the API without one, and accepts the
  admin token it generated and printed on first start.
- the image with a certificate mounted at /etc/sonomap/tls: https:// only,
  and its HEALTHCHECK passes over TLS.

Both publish 127.0.0.1:8080, as a user would run them. Exits 77 (skipped)
with one line when Podman cannot run here or the port is taken. Standard
library only.

  tests/containers/deploy_test.py [--build build]
"""

import argparse
import json
import os
import re
import socket
import ssl
import subprocess
import sys
import tempfile
import urllib.error
import urllib.request

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fleet_test  # noqa: E402  (its podman, logs, check and wait helpers)
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "security"))
import tls_test  # noqa: E402  (its certificates)

REPO = fleet_test.REPO
DEPLOY = os.path.join(REPO, "deploy")
VIEWER_TOKEN = "replace-me-viewer-0123456789abcdef"  # deploy/examples/auth


def get(path, token):
    req = urllib.request.Request(f"http://127.0.0.1:8080{path}", headers={"Authorization": f"Bearer {token}"} if token else {})
    with urllib.request.urlopen(req, timeout=10) as r:
        return r.status, r.read()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", default=os.path.join(REPO, "build"))
    parser.parse_args()
    if (missing := fleet_test.podman_missing()):
        print(f"SKIP: {missing}")
        return 77
    with socket.socket() as s:
        if s.connect_ex(("127.0.0.1", 8080)) == 0:
            print("SKIP: 127.0.0.1:8080 is in use; the manifests publish it")
            return 77
    fleet_test.build_image("localhost/sonomap:latest")
    compose = ["podman-compose", "-f", os.path.join(DEPLOY, "compose.yaml")]
    try:
        subprocess.run([*compose, "up", "-d"], capture_output=True, text=True, check=True, timeout=300)
        fleet_test.wait("the compose server", lambda: get("/api/v1/health", None)[0] == 200, 60)

        def closed():
            sessions = json.loads(get("/api/v1/sites/room/sessions", VIEWER_TOKEN)[1])
            return len(sessions) == 3 and all(s["status"] == "closed" for s in sessions) and sessions
        sessions = fleet_test.wait("three closed sessions", closed, 300, every_s=2)
        sessions = json.loads(get("/api/v1/sites/room/sessions", VIEWER_TOKEN)[1])
        fleet_test.check(all(s["frame_count"] == 602 for s in sessions),
                         f"compose: three agents streamed one site with auth on ({[s['frame_count'] for s in sessions]} frames)")
        status, page = get("/", None)
        fleet_test.check(status == 200 and b"Sonomap" in page, "compose: the server serves the viewer's page")
    finally:
        subprocess.run([*compose, "down", "-v"], capture_output=True, text=True, timeout=300)
    kube = os.path.join(DEPLOY, "kube.yaml")
    try:
        fleet_test.podman("kube", "play", kube, timeout=300)
        fleet_test.wait("the kube server", lambda: get("/api/v1/health", None)[0] == 200, 60)
        fleet_test.check(True, "kube: the Deployment's server answers /api/v1/health without a token")
        try:
            get("/api/v1/sites", None)
            fleet_test.check(False, "kube: the API needs a token")
        except urllib.error.HTTPError as e:
            fleet_test.check(e.code == 401, f"kube: the API needs a token ({e.code})")
        printed = re.findall(r"admin token: ([0-9a-f]+)", fleet_test.logs("sonomap-server-pod-0-server"))
        fleet_test.check(len(printed) == 1 and get("/api/v1/sites", printed[0])[0] == 200,
                         "kube: the admin token made on first start is printed once and accepted")
    finally:
        fleet_test.podman("kube", "down", kube, check_rc=False, timeout=300)
        fleet_test.podman("volume", "rm", "-f", "sonomap-data", check_rc=False)
    # TLS: a certificate mounted at /etc/sonomap/tls; the health check speaks it too.
    with tempfile.TemporaryDirectory(prefix="sonomap-deploy-tls-") as certs:
        tls_test.make_certificates(certs)
        os.rename(os.path.join(certs, "server.pem"), os.path.join(certs, "tls.crt"))
        os.rename(os.path.join(certs, "server.key"), os.path.join(certs, "tls.key"))
        for name in os.listdir(certs):
            os.chmod(os.path.join(certs, name), 0o644)  # the image's user reads them (a test's key only)
        os.chmod(certs, 0o755)
        try:
            fleet_test.podman("run", "-d", "--name", "sonomap-tls", "-p", "127.0.0.1:8080:8080",
                              "-v", f"{certs}:/etc/sonomap/tls:ro", "localhost/sonomap:latest", timeout=120)
            trusted = ssl.create_default_context(cafile=os.path.join(certs, "ca.pem"))

            def healthy():
                with urllib.request.urlopen("https://localhost:8080/api/v1/health", timeout=10, context=trusted) as r:
                    return r.status == 200
            fleet_test.wait("the TLS server", healthy, 60)
            fleet_test.check(True, "tls: with tls.crt and tls.key mounted the image serves https:// (verified against the CA)")
            probe = subprocess.run(["podman", "healthcheck", "run", "sonomap-tls"], capture_output=True, text=True, timeout=60)
            fleet_test.check(probe.returncode == 0, f"tls: the image's HEALTHCHECK passes over TLS ({probe.returncode} {probe.stdout.strip()})")
        finally:
            fleet_test.podman("rm", "-f", "-v", "sonomap-tls", check_rc=False, timeout=120)
    return fleet_test.result()


if __name__ == "__main__":
    sys.exit(main())
