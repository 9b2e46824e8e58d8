#!/usr/bin/env python3
"""The Hardening issue's second round: new bad inputs and attacks, written
after its findings were fixed, one per line of a table, by class. Each case
runs the real binaries and checks the exit code, that the message names what
it should, and that nothing was changed or left behind. Not part of ctest
(the defects it found have their own tests); run it by hand as root:

    python3 tests/bad_input/second_round.py [BUILD_DIR]

It prints every case and the count per class."""
import json, os, shutil, socket, subprocess, sys, tempfile, time, urllib.request, urllib.error, stat
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BUILD = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "build"))
A = os.path.join(BUILD, "bin", "sonomap-agent")
S = os.path.join(BUILD, "bin", "sonomap-server")
SC = os.path.join(ROOT, "robot_agent", "scenarios", "room-1src.json")
W = tempfile.mkdtemp(prefix="sonomap_second_round_")
os.chmod(W, 0o755)  # the read-only-folder case runs as nobody
results = []
def run(args, **kw):
    p = subprocess.run(args, capture_output=True, text=True, timeout=120, **kw)
    return p.returncode, p.stdout + p.stderr
def case(cls, name, args, code, says, before=None, after=None):
    if before: before()
    rc, out = run(args)
    ok = rc == code and says in out and "terminate called" not in out and "WARN" not in out
    if after: ok = after() and ok
    results.append((cls, name, ok, rc, out.strip().splitlines()[-1] if out.strip() else ""))
def scen(change, name):
    s = json.load(open(SC)); change(s); p = f"{W}/{name}.json"; json.dump(s, open(p, "w")); return p
def text_scen(fn, name):
    t = open(SC).read(); p = f"{W}/{name}.json"; open(p, "w").write(fn(t)); return p
rec = f"{W}/rec"; run([A, "record", "--scenario", SC, "--out", rec, "--duration", "1.5", "--quiet"])
frames = f"{W}/f.frames"; run([A, "simulate", "--scenario", SC, "--duration", "1.5", "--quiet", "--out", frames])
def rec_copy(name, meta=None, text=None):
    d = f"{W}/{name}"; shutil.copytree(rec, d)
    if meta: m = json.load(open(f"{d}/meta.json")); meta(m); json.dump(m, open(f"{d}/meta.json", "w"))
    if text: t = open(f"{d}/meta.json").read(); open(f"{d}/meta.json", "w").write(text(t))
    return d
D = "data destroyed"
# symlink to a device, a socket, a hard link to the scenario, a PGM beside map --out that is the input
os.symlink("/dev/null", f"{W}/null-link")
case(D, "--out a symlink to /dev/null", [A, "simulate", "--scenario", SC, "--duration", "0.5", "--out", f"{W}/null-link"], 1, "character device",
     after=lambda: os.path.islink(f"{W}/null-link") and stat.S_ISCHR(os.stat("/dev/null").st_mode))
sock = socket.socket(socket.AF_UNIX); sock.bind(f"{W}/sock")
case(D, "--out onto a Unix socket", [A, "simulate", "--scenario", SC, "--duration", "0.5", "--out", f"{W}/sock"], 1, "is a socket",
     after=lambda: stat.S_ISSOCK(os.stat(f"{W}/sock").st_mode))
shutil.copy(SC, f"{W}/sc.json"); os.link(f"{W}/sc.json", f"{W}/hard.frames")
case(D, "--out a hard link of the scenario", [A, "simulate", "--scenario", f"{W}/sc.json", "--duration", "0.5", "--out", f"{W}/hard.frames"], 1, "would overwrite the input",
     after=lambda: open(f"{W}/sc.json").read() == open(SC).read())
shutil.copy(SC, f"{W}/m.pgm")
case(D, "map --out whose PGM is the scenario", [A, "map", "--scenario", f"{W}/m.pgm", "--out", f"{W}/m.yaml"], 1, "would overwrite the input",
     after=lambda: open(f"{W}/m.pgm").read() == open(SC).read())
case(D, "doa --out inside the recording (meta.json)", [A, "doa", "--recording", rec, "--out", f"{rec}/meta.json"], 1, "would overwrite the input")
os.symlink(f"{W}/sp.db", f"{W}/sp-link.frames")
case(D, "--spool and --out one file through a link", [A, "simulate", "--scenario", SC, "--duration", "0.5", "--out", f"{W}/sp-link.frames", "--server", "ws://127.0.0.1:1", "--site", "s", "--robot", "r", "--spool", f"{W}/sp.db", "--give-up-after", "3"], 1, "same file")
shutil.copy(frames, f"{W}/frames-as-db")
def db_intact(p, ref): return lambda: open(p, "rb").read() == open(ref, "rb").read() and not os.path.exists(p + "-wal") and not os.path.exists(p + ".lock")
case(D, "--db on a frames file", [S, "--db", f"{W}/frames-as-db", "--listen", "127.0.0.1:0"], 1, "frames-as-db", after=db_intact(f"{W}/frames-as-db", frames))
subprocess.run(["/usr/bin/python3", "-c", f"import sqlite3; c=sqlite3.connect('{W}/other.db'); c.execute('create table t(x)'); c.execute('pragma user_version=7'); c.commit()"])
shutil.copy(f"{W}/other.db", f"{W}/other-ref.db")
case(D, "--db on another program's SQLite (user_version 7)", [S, "--db", f"{W}/other.db", "--listen", "127.0.0.1:0"], 1, "other.db", after=db_intact(f"{W}/other.db", f"{W}/other-ref.db"))
H = "hangs and silent acceptance"
big = scen(lambda s: s["world"]["walls"].append({"points": [[1 + 0.0004 * i, 4.5] for i in range(5001)], "thickness": 0.05}), "big5000")
case(H, "a 5,000-segment wall at order 2", [A, "simulate", "--scenario", big, "--duration", "1", "--quiet"], 1, "image sources")
big1 = scen(lambda s: (s["world"]["walls"].append({"points": [[1 + 0.0004 * i, 4.5] for i in range(5001)], "thickness": 0.05}), s["acoustics"].update(reflection_order=0)), "big5000o0")
t0 = time.time(); case(H, "a 5,000-segment wall at order 0 runs (with progress)", [A, "simulate", "--scenario", big1, "--duration", "2"], 0, "real time")
results[-1] = results[-1][:2] + (results[-1][2] and time.time() - t0 < 30,) + results[-1][3:]
o6 = scen(lambda s: (s["acoustics"].update(reflection_order=6), s["world"]["walls"].append({"points": [[2, 2], [2.4, 2], [2.4, 2.4], [2, 2.4]], "closed": True, "thickness": 0.05})), "o6")
t0 = time.time(); case(H, "order 6 with a box (8 segments, 1.6e5 images: inside the bounds) runs", [A, "simulate", "--scenario", o6, "--duration", "1", "--quiet"], 0, "real time")
results[-1] = results[-1][:2] + (results[-1][2] and time.time() - t0 < 60,) + results[-1][3:]; print("order 6:", round(time.time() - t0, 1), "s")
dup = text_scen(lambda t: t.replace('"absorption": 0.25', '"absorption": 0.25, "absorption": 0.9', 1), "dupwall")
case(H, "duplicate key inside walls[0]", [A, "map", "--scenario", dup, "--out", f"{W}/d.yaml"], 1, "world.walls[0].absorption is given twice")
case(H, "--duration nan", [A, "simulate", "--scenario", SC, "--duration", "nan"], 1, "--duration: expected a number, got \"nan\"")
case(H, "--duration inf", [A, "simulate", "--scenario", SC, "--duration", "inf"], 1, "--duration: expected a number, got \"inf\"")
case(H, "--particles 0", [A, "simulate", "--scenario", SC, "--duration", "0.5", "--particles", "0"], 1, "--particles")
case(H, "--azimuths 1e9", [A, "simulate", "--scenario", SC, "--duration", "0.5", "--azimuths", "1000000000"], 1, "azimuths")
r = rec_copy("fs0", meta=lambda m: m.update(fs=0))
case(H, "meta.json fs 0", [A, "inspect", "--recording", r], 1, "fs")
r = rec_copy("dupmeta", text=lambda t: t.replace('"seed":', '"seed":1,"seed":', 1))
case(H, "meta.json seed twice", [A, "inspect", "--recording", r], 1, "the key seed is given twice")
r = rec_copy("csvnan"); lines = open(f"{r}/laser_front.csv").read().splitlines(); cells = lines[2].split(","); cells[5] = "nan"; lines[2] = ",".join(cells); open(f"{r}/laser_front.csv", "w").write("\n".join(lines) + "\n")
case(H, "laser range nan", [A, "inspect", "--recording", r], 1, "laser_front.csv")
r = rec_copy("odoback"); lines = open(f"{r}/odometry.csv").read().splitlines(); lines[3], lines[4] = lines[4], lines[3]; open(f"{r}/odometry.csv", "w").write("\n".join(lines) + "\n")
case(H, "odometry rows out of order", [A, "inspect", "--recording", r], 1, "odometry.csv")
shifted = scen(lambda s: (s["world"].update(bounds=[[0.5, 0.5], [7.5, 6.5]]), s["world"]["walls"][0].update(points=[[1, 1], [7, 1], [7, 6], [1, 6]]), s["sources"][0].update(position=[4, 3.5]), s["robot"].update(start=[2.4, 2.0, 0], path=[[5.6, 2.0], [5.6, 5.0], [2.4, 5.0], [2.4, 2.0]])), "shifted")
case(H, "--map of this world 1 m off (another frame)", [A, "simulate", "--scenario", shifted, "--map", f"{rec}/map.yaml", "--duration", "0.5"], 1, "is not a map of this world")
open(f"{W}/auth-empty-sites", "w").write("0123456789abcdef0 agent r1 sites=\n")
case(H, "auth: sites= with no site", [S, "--auth", f"{W}/auth-empty-sites", "--db", f"{W}/a.db", "--listen", "127.0.0.1:0"], 2, "sites=: expected at least one site name",
     after=lambda: not os.path.exists(f"{W}/a.db"))
open(f"{W}/auth-viewer-robot", "w").write("0123456789abcdef0 viewer r1\n")
case(H, "auth: viewer with a robot id", [S, "--auth", f"{W}/auth-viewer-robot", "--db", f"{W}/b.db", "--listen", "127.0.0.1:0"], 2, "a viewer token takes no robot id",
     after=lambda: not os.path.exists(f"{W}/b.db"))
case(H, "--message-timeout 0", [S, "--message-timeout", "0", "--db", f"{W}/c.db", "--listen", "127.0.0.1:0"], 2, "--message-timeout",
     after=lambda: not os.path.exists(f"{W}/c.db"))
M = "misleading messages"
one = scen(lambda s: s["robot"]["array"].update(mics=1), "one")
case(M, "doa-less record of one microphone works", [A, "record", "--scenario", one, "--out", f"{W}/rec1", "--duration", "0.5", "--quiet"], 0, "")
case(M, "replay of a one-microphone recording", [A, "replay", "--recording", f"{W}/rec1"], 1, "microphone")
os.makedirs(f"{W}/ro", exist_ok=True); os.chmod(f"{W}/ro", 0o555)
case(M, "--plot into a read-only folder (as nobody)", ["su", "nobody", "-s", "/bin/sh", "-c", f"{A} doa --recording {rec} --plot {W}/ro/x.png --quiet"], 1, "cannot write in the folder")
open(f"{W}/bad.png", "w").write("not a png")
open(f"{W}/bad.yaml", "w").write("image: bad.png\nresolution: 0.05\norigin: [0, 0, 0]\n")
case(M, "--map whose image is not an image", [A, "simulate", "--scenario", SC, "--map", f"{W}/bad.yaml", "--duration", "0.5"], 1, "image: cannot read")
# Server, as an attacker
X = "server, as an attacker"
open(f"{W}/auth", "w").write("agent-token-0123456789 agent r1 sites=lab\nadmin-token-0123456789 admin\nviewer-token-012345678 viewer\n")
srv = subprocess.Popen([S, "--db", f"{W}/s.db", "--listen", "127.0.0.1:0", "--auth", f"{W}/auth", "--max-map-cells", "200000"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
port = None
for line in srv.stdout:
    if "listening" in line and ":" in line:
        port = int(line.strip().split(":")[-1].split()[0].strip("/")); break
def rest(path, token="admin-token-0123456789", method="GET", body=None):
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}", method=method, data=body, headers={"Authorization": "Bearer " + token})
    try:
        with urllib.request.urlopen(req, timeout=10) as r: return r.status, r.read().decode(errors="replace")
    except urllib.error.HTTPError as e: return e.code, e.read().decode(errors="replace")
def rcase(name, path, code, says, **kw):
    st, body = rest(path, **kw)
    results.append((X, name, st == code and says in body, st, body[:150]))
rc, out = run([A, "simulate", "--scenario", SC, "--duration", "2", "--quiet", "--server", f"ws://127.0.0.1:{port}", "--site", "other", "--robot", "r1", "--token", "agent-token-0123456789", "--spool", f"{W}/sp1.db", "--give-up-after", "20"])
results.append((X, "agent token scoped to lab writing site other", rc == 1 and 'may not write site "other"' in out, rc, out.strip().splitlines()[-1]))
rc, out = run([A, "simulate", "--scenario", SC, "--duration", "2", "--quiet", "--server", f"ws://127.0.0.1:{port}", "--site", "lab", "--robot", "r1", "--token", "agent-token-0123456789", "--spool", f"{W}/sp2.db", "--give-up-after", "20"])
results.append((X, "the same token on its site", rc == 0, rc, out.strip().splitlines()[-1] if out.strip() else ""))
rcase("bbox=1e308,...", "/api/v1/sites/lab/layers/intensity?bbox=1e308,1e308,1e308,1e308", 400, "holds no cell")
rcase("bbox=-1e308,...", "/api/v1/sites/lab/layers/intensity?bbox=-1e308,-1e308,1e308,1e308", 200, "\"width\":140")
rcase("bbox with three numbers", "/api/v1/sites/lab/layers/intensity?bbox=0,0,1", 400, "bbox: expected")
rcase("bbox=inf", "/api/v1/sites/lab/layers/intensity?bbox=0,0,inf,1", 400, "bbox: expected")
rcase("bbox twice", "/api/v1/sites/lab/layers/intensity?bbox=0,0,1,1&bbox=0,0,2,2", 400, "bbox")
rcase("rebuild body with a key twice", "/api/v1/sites/lab/rebuild", 400, "is given twice", method="POST",
      body=b'{"parameters": {"intensity": {"delta_m": 0.1, "delta_m": 0.5}}}')
rcase("rebuild body with parameters twice", "/api/v1/sites/lab/rebuild", 400, "the key parameters is given twice", method="POST",
      body=b'{"parameters": {}, "parameters": {"intensity": {"delta_m": 1}}}')
rcase("layers png with bbox (not taken)", "/api/v1/sites/lab/layers/intensity.png?bbox=0,0,1,1", 400, "unknown parameter")
rcase("viewer token rebuilds", "/api/v1/sites/lab/rebuild", 403, "admin", method="POST", token="viewer-token-012345678", body=b"{}")
# A trickled message after the Welcome: AgentProtocolTest.AMessageTrickledAfterTheWelcomeIsCut.
srv.terminate(); srv.wait(timeout=10)
os.chmod(f"{W}/ro", 0o755); shutil.rmtree(W, ignore_errors=True)
by = {}
for cls, name, ok, rc, last in results:
    by.setdefault(cls, [0, 0]); by[cls][0] += ok; by[cls][1] += 1
    print(("ok   " if ok else "FAIL ") + f"[{cls}] {name}: exit {rc}: {last[:160]}")
print()
for cls, (ok, n) in by.items(): print(f"{cls}: {ok}/{n}")
sys.exit(0 if all(ok == n for ok, n in by.values()) else 1)
