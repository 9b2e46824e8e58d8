"""End-to-end tests of multi-session and fleet maps: real servers on real
SQLite files, real simulated agents streaming over WebSockets, answers over
REST. Run by ctest (the release build); `--build DIR` picks the binaries.

  /usr/bin/python3 tests/accuracy/sessions_test.py --build build
"""

import io
import json
import os
import signal
import sqlite3
import sys
import tempfile
import time
import unittest
import zipfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import harness  # noqa: E402

BUILD = os.path.join(harness.REPO, "build")


def scenario(name):
    with open(harness.scenario_path(name)) as f:
        return json.load(f)


def near(source, position, radius=0.3):
    return ((source["x"] - position[0]) ** 2 + (source["y"] - position[1]) ** 2) ** 0.5 <= radius


def changes_by_truth(changes, truth):
    """{true source id: kind} for the changes near a true source."""
    out = {}
    for c in changes:
        where = c["to"] or c["from"]
        for t in truth:
            if near(where, t["position"]):
                out[t["id"]] = c["kind"]
    return out


class SessionsTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory(prefix="sonomap-sessions-")
        self.dir = self.tmp.name

    def tearDown(self):
        self.tmp.cleanup()

    def path(self, name):
        return os.path.join(self.dir, name)

    def session_ids(self, server, site):
        return [s["id"] for s in server.get_json(f"/api/v1/sites/{site}/sessions")]

    def export_map(self, server, site):
        """The site's map as the robots of later sessions localise on it."""
        status, body, kind = server.request(f"/api/v1/sites/{site}/export/ros")
        self.assertEqual((status, kind), (200, "application/zip"))
        folder = self.path(site + "-map")
        zipfile.ZipFile(io.BytesIO(body)).extractall(folder)
        return os.path.join(folder, site + ".yaml")

    def test_a_source_switched_off_has_disappeared_and_the_others_are_unchanged(self):
        with harness.Server(BUILD, self.path("db")) as server:
            harness.run_agent(BUILD, server, harness.scenario_path("corridor-3src"), "plant", "r1", self.path("s1"))
            site_map = self.export_map(server, "plant")
            harness.run_agent(BUILD, server, harness.scenario_path("corridor-2src"), "plant", "r1", self.path("s2"),
                              extra=["--map", site_map])
            first, second = self.session_ids(server, "plant")
            # Paper 1's engine on paper 1's corridor. (The fused answer's
            # confidence, measured on generated worlds where the intensity
            # engine alone is right a quarter of the time, calls these
            # intensity-only sources doubtful, so its changes hold none of
            # them; it must not invent any either.)
            fused = server.get_json(f"/api/v1/sites/plant/changes?from_session={first}&to_session={second}")
            self.assertFalse([c for c in fused["changes"] if c["kind"] == "appeared"], fused)
            answer = server.get_json(f"/api/v1/sites/plant/changes?method=intensity&from_session={first}&to_session={second}")
            kinds = changes_by_truth(answer["changes"], scenario("corridor-3src")["sources"])
            self.assertEqual(kinds, {"S1": "unchanged", "S2": "disappeared", "S3": "unchanged"}, answer)
            # What each session heard: the three sources, then S1 and S3 and
            # nothing where S2 was; the live map keeps S2 as last heard in the
            # first session.
            truth = {t["id"]: t["position"] for t in scenario("corridor-3src")["sources"]}
            heard = [server.get_json(f"/api/v1/sites/plant/sources?method=intensity&session={s}") for s in (first, second)]
            self.assertEqual([sorted(k for k, p in truth.items() if any(near(x, p) for x in h[:3])) for h in heard],
                             [["S1", "S2", "S3"], ["S1", "S3"]], heard)
            self.assertFalse(any(near(x, truth["S2"], 1.0) for x in heard[1]), heard[1])
            live = server.get_json("/api/v1/sites/plant/sources?method=intensity")
            s2 = [s for s in live if near(s, truth["S2"])]
            self.assertEqual([(s["first_session"], s["last_session"]) for s in s2], [(first, first)])
            # The renders and the grids of the same map.
            status, png, kind = server.request("/api/v1/sites/plant/layers/intensity.png?sector=max")
            self.assertEqual((status, kind, png[:8]), (200, "image/png", b"\x89PNG\r\n\x1a\n"))
            grid = server.get_json("/api/v1/sites/plant/layers/intensity?sector=2")
            self.assertEqual(len(grid["values"]), grid["width"] * grid["height"])
            status, body, kind = server.request("/api/v1/sites/plant/sources.geojson")
            self.assertEqual(json.loads(body)["type"], "FeatureCollection")

    def test_each_new_source_appears_in_the_session_that_hears_it(self):
        # The room's sources two, three, four, one session each. The path
        # takes 56 s; the robot then stands 29 s at its end, 0.85 m from C:
        # a cell needs more than 100 updates (K_min) before the intensity map
        # shows it, and the path passes C only briefly (the ray-tracing
        # engines are the ones for such worlds).
        names = ["room7x4-onwall-2src", "room7x4-onwall-3src", "room7x4-onwall-4src"]
        with harness.Server(BUILD, self.path("db")) as server:
            site_map = None
            for k, name in enumerate(names):
                extra = ["--duration", "85"] + (["--map", site_map] if site_map else [])
                harness.run_agent(BUILD, server, harness.scenario_path(name), "room", "r1", self.path(f"s{k}"), extra=extra)
                if not site_map:
                    site_map = self.export_map(server, "room")
            ids = self.session_ids(server, "room")
            truth = scenario("room7x4-onwall-4src")["sources"]
            for k in (1, 2):
                answer = server.get_json(f"/api/v1/sites/room/changes?from_session={ids[k - 1]}&to_session={ids[k]}")
                kinds = changes_by_truth(answer["changes"], truth)
                new = {3: "C", 4: "D"}[k + 2]
                self.assertEqual(kinds.get(new), "appeared", (k, answer))
                for old in [t["id"] for t in truth[:k + 1]]:
                    self.assertIn(kinds.get(old), ("unchanged", "level_changed"), (k, old, answer))

    def test_two_robots_at_once_make_one_map_with_every_source(self):
        with harness.Server(BUILD, self.path("db")) as server:
            agents = [harness.start_agent(BUILD, server, harness.scenario_path("corridor-3src"), "plant", robot,
                                          self.path(robot), seed=seed)
                      for robot, seed in (("r1", 1), ("r2", 7))]
            for a in agents:
                harness.finish_agent(a)
            sessions = server.get_json("/api/v1/sites/plant/sessions")
            self.assertEqual(sorted(s["robot"] for s in sessions), ["r1", "r2"])
            # Paper 1's engine on its corridor: the map both robots made. The
            # fused answer lists only the sources it is confident of, each of
            # them a true one (an image behind the end wall is none).
            truth = scenario("corridor-3src")["sources"]
            live = server.get_json("/api/v1/sites/plant/sources?method=intensity")
            for t in truth:
                self.assertTrue(any(near(s, t["position"]) for s in live[:3]), (t["id"], live[:4]))
            answer = server.get_json("/api/v1/sites/plant/sources")
            self.assertTrue(answer and all(any(near(s, t["position"]) for t in truth) for s in answer), answer)
            # Each session also heard every source by itself (some engine of it:
            # the fused candidates, the doubtful too).
            for s in sessions:
                heard = server.get_json(f"/api/v1/sites/plant/sources?session={s['id']}&min_confidence=0")
                self.assertEqual(len([x for x in heard if any(near(x, t["position"]) for t in truth)]), 3, (s, heard))

    def test_a_rebuild_recomputes_the_same_map_and_takes_new_parameters(self):
        with harness.Server(BUILD, self.path("db")) as server:
            harness.run_agent(BUILD, server, harness.scenario_path("room-1src"), "room", "r1", self.path("s"))
            before = server.get_json("/api/v1/sites/room/sources")
            status, body, _ = server.request("/api/v1/sites/room/rebuild", method="POST", body=b"")
            self.assertEqual(status, 202, body)
            job_url = json.loads(body)["status_url"]
            job = harness.wait_for(lambda: (lambda j: j if j["state"] in ("done", "failed") else None)(
                server.get_json(job_url)), 120, "the rebuild")
            self.assertEqual(job["state"], "done", job)
            self.assertEqual(server.get_json("/api/v1/sites/room/sources"), before)  # bit for bit, through JSON
            status, body, _ = server.request("/api/v1/sites/room/rebuild", method="POST",
                                             body=json.dumps({"parameters": {"intensity": {"sectors": 8}}}).encode())
            self.assertEqual(status, 202, body)
            harness.wait_for(lambda: server.get_json(json.loads(body)["status_url"])["state"] == "done", 120, "the rebuild")
            self.assertEqual(len(server.get_json("/api/v1/sites/room/sources")[0]["sectors"]), 8)
            self.assertEqual(server.get_json("/api/v1/sites/room")["parameters"], {"intensity": {"sectors": 8}})

    def stored_cells(self, db_path):
        with sqlite3.connect(db_path) as db:
            return db.execute("SELECT engine, cell, data FROM engine_cells ORDER BY engine, cell").fetchall()

    def test_killed_mid_session_the_map_equals_an_undisturbed_runs(self):
        world = harness.scenario_path("corridor-3src")
        with harness.Server(BUILD, self.path("calm.db")) as server:
            harness.run_agent(BUILD, server, world, "plant", "r1", self.path("calm-spool"))
            calm_sources = server.get_json("/api/v1/sites/plant/sources")
        port = harness.free_port()
        server = harness.Server(BUILD, self.path("killed.db"), port=port)
        agent = harness.start_agent(BUILD, server, world, "plant", "r1", self.path("killed-spool"), extra=["--realtime"])
        try:
            harness.wait_for(lambda: (lambda s: s and s[0]["frame_count"] >= 150)(
                server.get_json("/api/v1/sites/plant/sessions") if server.request("/api/v1/sites")[0] == 200
                and server.get_json("/api/v1/sites") else None), 120, "150 frames stored")
            server.kill()
            time.sleep(1.0)
            server = harness.Server(BUILD, self.path("killed.db"), port=port)
            harness.finish_agent(agent)
            killed_sources = server.get_json("/api/v1/sites/plant/sources")
        finally:
            if agent.poll() is None:
                agent.send_signal(signal.SIGKILL)
            server.stop()
        self.assertEqual(killed_sources, calm_sources)
        calm, killed = self.stored_cells(self.path("calm.db")), self.stored_cells(self.path("killed.db"))
        self.assertGreater(len(calm), 100)
        self.assertEqual(len(killed), len(calm))
        self.assertTrue(killed == calm, "the stored cells differ")


if __name__ == "__main__":
    if "--build" in sys.argv:
        i = sys.argv.index("--build")
        BUILD = os.path.abspath(sys.argv[i + 1])
        del sys.argv[i:i + 2]
    unittest.main(verbosity=2)
