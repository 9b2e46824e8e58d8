#!/usr/bin/env python3
"""TLS on loopback with a certificate made for the run (a CA of the test's own
signs the server's, made with Debian's openssl): the server's start-up
refusals, https:// REST and wss:// agents and viewers that verify the
certificate and its name, and what a client that does not trust it, or
speaks plain text to it, gets. Standard library only.

  tests/security/tls_test.py [--build build]
"""

import argparse
import base64
import json
import os
import socket
import ssl
import subprocess
import sys
import tempfile
import urllib.error
import urllib.request

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "accuracy"))
import harness  # noqa: E402

AGENT_TOKEN = "tls-agent-r1-0123456789abcdef"
ADMIN_TOKEN = "tls-admin-0123456789abcdef"
failures = []


def check(ok, message):
    print(("ok   " if ok else "FAIL ") + message, flush=True)
    if not ok:
        failures.append(message)


def openssl(*args):
    subprocess.run(["openssl", *args], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def make_certificates(folder):
    """ca.pem/ca.key; server.pem/key for localhost and 127.0.0.1; other.pem/key for another name."""
    p = lambda name: os.path.join(folder, name)  # noqa: E731
    openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes", "-keyout", p("ca.key"),
            "-out", p("ca.pem"), "-days", "2", "-subj", "/CN=Sonomap test CA")
    for name, san in (("server", "DNS:localhost,IP:127.0.0.1"), ("other", "DNS:other.example")):
        openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes", "-keyout", p(name + ".key"),
                "-out", p(name + ".csr"), "-subj", "/CN=" + san.split(",")[0][4:])
        with open(p(name + ".ext"), "w") as f:
            f.write(f"subjectAltName={san}\n")
        openssl("x509", "-req", "-in", p(name + ".csr"), "-CA", p("ca.pem"), "-CAkey", p("ca.key"), "-CAcreateserial",
                "-out", p(name + ".pem"), "-days", "2", "-extfile", p(name + ".ext"))
    # expired.pem: the server's key and name, valid until yesterday.
    openssl("x509", "-req", "-in", p("server.csr"), "-CA", p("ca.pem"), "-CAkey", p("ca.key"), "-CAcreateserial",
            "-out", p("expired.pem"), "-days", "-1", "-extfile", p("server.ext"))


def server_refuses(build, args, expected, what):
    r = subprocess.run([harness.binary(build, "sonomap-server"), *args], capture_output=True, text=True, timeout=30)
    lines = r.stderr.strip().splitlines()
    check(r.returncode == 2 and len(lines) == 1 and expected in r.stderr,
          f"{what}: exit {r.returncode}, one line: {r.stderr.strip()!r}")


def agent(build, tmp, url, robot, extra=(), duration="2", timeout=120):
    spool = os.path.join(tmp, f"spool-{robot}-{len(os.listdir(tmp))}.db")
    return subprocess.run([harness.binary(build, "sonomap-agent"), "simulate", "--scenario",
                           os.path.join(harness.SCENARIOS, "room-1src.json"), "--duration", duration, "--server", url,
                           "--site", "tls", "--robot", robot, "--token", AGENT_TOKEN, "--spool", spool, "--quiet",
                           *extra], capture_output=True, text=True, timeout=timeout)


def https_get(port, path, context, host="localhost", token=ADMIN_TOKEN):
    req = urllib.request.Request(f"https://{host}:{port}{path}", headers={"Authorization": "Bearer " + token})
    with urllib.request.urlopen(req, timeout=30, context=context) as reply:
        return reply.status, reply.read()


def wss_upgrade(port, path, context):
    """The status line of a WebSocket upgrade over TLS."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as raw:
        with context.wrap_socket(raw, server_hostname="localhost") as s:
            key = base64.b64encode(os.urandom(16)).decode()
            s.sendall((f"GET {path} HTTP/1.1\r\nHost: localhost:{port}\r\nConnection: Upgrade\r\nUpgrade: websocket\r\n"
                       f"Sec-WebSocket-Version: 13\r\nSec-WebSocket-Key: {key}\r\n"
                       f"Authorization: Bearer {ADMIN_TOKEN}\r\n\r\n").encode())
            return s.recv(4096).split(b"\r\n", 1)[0].decode()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", default=os.path.join(harness.REPO, "build"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="sonomap-tls-") as tmp:
        certs = os.path.join(tmp, "certs")
        os.makedirs(certs)
        make_certificates(certs)
        c = lambda name: os.path.join(certs, name)  # noqa: E731
        auth = os.path.join(tmp, "auth")
        with open(auth, "w") as f:
            f.write(f"{AGENT_TOKEN} agent r1\n{ADMIN_TOKEN} admin\n")
        db = os.path.join(tmp, "refused.db")

        # Start-up: one clear line each, before any database is made.
        server_refuses(args.build, ["--db", db, "--tls-cert", c("server.pem")], "--tls-cert needs --tls-key", "a cert without its key")
        server_refuses(args.build, ["--db", db, "--tls-cert", c("server.pem"), "--tls-key", c("other.key")],
                       "not the private key of the certificate", "another certificate's key")
        server_refuses(args.build, ["--db", db, "--tls-cert", c("server.ext"), "--tls-key", c("server.key")],
                       "not a PEM certificate chain", "a cert file that is not PEM")
        server_refuses(args.build, ["--db", db, "--tls-cert", os.path.join(tmp, "none.pem"), "--tls-key", c("server.key")],
                       "not a file", "a cert file that is not there")
        server_refuses(args.build, ["--db", db, "--tls-cert", c("expired.pem"), "--tls-key", c("server.key")],
                       "the certificate expired on", "an expired certificate")
        server_refuses(args.build, ["--db", db, "--listen", "0.0.0.0:0", "--auth", auth],
                       "refusing --auth on 0.0.0.0 without TLS", "plain-text --auth off loopback")
        check(not os.path.exists(db), "no database was created by the refused starts")
        # --insecure: a proxy in front terminates TLS. It starts (and is stopped at once).
        insecure = subprocess.Popen([harness.binary(args.build, "sonomap-server"), "--db", os.path.join(tmp, "insecure.db"),
                                     "--listen", "0.0.0.0:0", "--auth", auth, "--insecure"],
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        first = insecure.stdout.readline()
        insecure.terminate()
        insecure.wait(timeout=30)
        check(first.startswith("listening on http://0.0.0.0:"), f"--insecure lets --auth listen off loopback in plain text: {first.strip()!r}")

        server = harness.Server(args.build, os.path.join(tmp, "tls.db"),
                                ["--auth", auth, "--tls-cert", c("server.pem"), "--tls-key", c("server.key")])
        try:
            port = server.port
            check(any(f"listening on https://127.0.0.1:{port}" in line for line in server.log), "the server says https://")
            trusted = ssl.create_default_context(cafile=c("ca.pem"))
            status, body = https_get(port, "/api/v1/health", trusted)
            check(status == 200 and json.loads(body)["status"] == "ok", f"https:// health with the CA: {status}")
            try:
                https_get(port, "/api/v1/health", ssl.create_default_context())
                check(False, "a client without the CA is refused")
            except (ssl.SSLError, urllib.error.URLError) as e:
                check("CERTIFICATE_VERIFY_FAILED" in str(e), f"a client without the CA fails to verify: {e}")
            # Browsers are told to keep to TLS, and the sign-in cookie never travels in the clear.
            req = urllib.request.Request(f"https://localhost:{port}/api/v1/login", method="POST",
                                         data=json.dumps({"token": ADMIN_TOKEN}).encode(),
                                         headers={"Content-Type": "application/json"})
            with urllib.request.urlopen(req, timeout=30, context=trusted) as reply:
                cookie, hsts = reply.headers.get("Set-Cookie", ""), reply.headers.get("Strict-Transport-Security", "")
            check("; Secure" in cookie and "HttpOnly" in cookie, f"the sign-in cookie is Secure over TLS: {cookie[:20]}...{cookie[-60:]}")
            check(hsts.startswith("max-age="), f"HSTS on every answer over TLS: {hsts!r}")
            # TLS 1.2 with a cipher without forward secrecy (AES128-SHA): no handshake.
            weak = ssl.create_default_context(cafile=c("ca.pem"))
            weak.maximum_version = ssl.TLSVersion.TLSv1_2
            weak.set_ciphers("AES128-SHA")
            try:
                https_get(port, "/api/v1/health", weak)
                check(False, "a TLS 1.2 client offering only AES128-SHA is refused")
            except (ssl.SSLError, urllib.error.URLError, ConnectionResetError) as e:
                check(True, f"a TLS 1.2 client offering only AES128-SHA is refused ({str(e)[:60]})")
            # Plain text on the TLS port: no HTTP answer, the connection is dropped.
            with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
                s.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
                try:
                    answer = s.recv(4096)
                except ConnectionResetError:
                    answer = b""
            check(not answer.startswith(b"HTTP/"), f"plain HTTP on the TLS port gets no HTTP answer ({answer[:20]!r})")

            # A wss:// agent with the CA: every frame stored.
            r = agent(args.build, tmp, f"wss://localhost:{port}", "r1", ["--ca", c("ca.pem")])
            check(r.returncode == 0 and "acked" in r.stdout, f"a wss:// agent with --ca streams: exit {r.returncode} "
                  f"{(r.stdout + r.stderr).strip().splitlines()[-4:]}")
            sessions = json.loads(https_get(port, "/api/v1/sites/tls/sessions", trusted)[1])
            sent = [line for line in r.stdout.splitlines() if "acked" in line]
            check(len(sessions) == 1 and sent and f"closed with {sessions[0]['frame_count']} frames" in sent[0],
                  f"frames sent = frames stored: {sent[:1]} vs {[s['frame_count'] for s in sessions]}")
            # Without the CA; with a certificate for another name: refused at once, one line, exit 1.
            r = agent(args.build, tmp, f"wss://localhost:{port}", "r1")
            check(r.returncode == 1 and "certificate is not trusted" in r.stderr and "--ca" in r.stderr,
                  f"a wss:// agent without --ca gives up at once: {r.stderr.strip()!r}")
            other = harness.Server(args.build, os.path.join(tmp, "other.db"),
                                   ["--auth", auth, "--tls-cert", c("other.pem"), "--tls-key", c("other.key")])
            try:
                r = agent(args.build, tmp, f"wss://localhost:{other.port}", "r1", ["--ca", c("ca.pem")])
                check(r.returncode == 1 and "does not name localhost" in r.stderr,
                      f"a certificate for another name is refused: {r.stderr.strip()!r}")
            finally:
                other.stop()
            # ws:// to the TLS server: retried, with a hint, until --give-up-after.
            r = agent(args.build, tmp, f"ws://localhost:{port}", "r1", ["--give-up-after", "2"])
            check(r.returncode == 1 and "use wss://" in r.stdout + r.stderr,
                  f"a ws:// agent on the TLS port is told to use wss:// ({r.stderr.strip().splitlines()[-1:]})")
            # The viewer's channel over TLS.
            line = wss_upgrade(port, "/ws/viewer", trusted)
            check(line.startswith("HTTP/1.1 101"), f"a wss:// viewer upgrade: {line!r}")
            metrics = https_get(port, "/metrics", trusted)[1].decode()
            failed = [line for line in metrics.splitlines() if line.startswith("sonomap_tls_handshake_failures_total")]
            check(failed and int(failed[0].split()[1]) >= 3,
                  f"the refused handshakes are counted: {failed}")
        finally:
            server.stop()
    print(f"{'FAILED' if failures else 'passed'}: {len(failures)} failure(s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
