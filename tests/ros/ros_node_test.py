#!/usr/bin/python3
"""The ROS node (ros/sonomap_ros) on a real roscore, launched with its own
launch file, fed a simulated recording's lasers, odometry and audio as ROS
messages published at their rates (tests/integration/recording_to_bag.py's
messages, stamped from now), streaming to a real sonomap-server. Checks:

- the node publishes the pose, the DoA peaks and (from the server's REST)
  the site's sources as markers;
- every engine's sources from the node's frames, and the site's on the
  server (REST), are those of a direct replay of the recording: as many,
  each within 0.25 m (two cells of the coarsest engine's map), since the
  audio is the same samples and only the particle filter's draws differ;
- the server closed the node's session with its frames;
- the agent reports its frames' latency from capture (the stamp of their
  last sample) to the server's acknowledgement, which must be positive (the
  bench, tests/bench/live_bench.py, prints it).

  tests/ros/ros_node_test.py BUILD_DIR   (from the repository's root)
"""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(REPO, "tests", "integration"))


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(cmd, **kw):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)
    if r.returncode != 0:
        raise SystemExit("FAIL: %s exited %d:\n%s" % (" ".join(cmd), r.returncode, r.stdout))
    return r.stdout


def wait_for(what, predicate, seconds):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.1)
    raise SystemExit("FAIL: %s within %d s" % (what, seconds))


def sources_of(agent, frames, out):
    run([agent, "sources", "--quiet", frames, "--out", out])
    found = {}
    for name in sorted(os.listdir(out)):
        if name.endswith(".sources.json"):
            found[name.split(".")[0]] = json.load(open(os.path.join(out, name)))
    return found


def main():
    build = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else os.path.join(REPO, "build"))
    agent, server_bin = os.path.join(build, "bin", "sonomap-agent"), os.path.join(build, "bin", "sonomap-server")
    tmp = tempfile.mkdtemp(prefix="sonomap-ros-node-")
    procs = []
    try:
        # A recording, its replay and its array file.
        rec = os.path.join(tmp, "rec")
        run([agent, "record", "--quiet", "--seed", "5", "--duration", "12", "--scenario",
             os.path.join(REPO, "robot_agent/scenarios/room-1src.json"), "--out", rec])
        run([agent, "replay", "--quiet", "--recording", rec, "--out", os.path.join(tmp, "replay.frames")])
        meta = json.load(open(os.path.join(rec, "meta.json")))
        array = {"format": "sonomap-array/1", "name": "recording's", "fs": meta["fs"], "full_scale_pa": 1.0,
                 "microphones": meta["microphones"],
                 "processing": {k: v for k, v in meta["processing"].items() if v is not None}}
        json.dump(array, open(os.path.join(tmp, "array.json"), "w"))

        # roscore, the server, the node.
        port = free_port()
        env = dict(os.environ, ROS_MASTER_URI="http://127.0.0.1:%d" % port, ROS_IP="127.0.0.1",
                   ROS_HOME=os.path.join(tmp, "ros"), ROS_LOG_DIR=os.path.join(tmp, "ros", "log"),
                   ROS_PACKAGE_PATH=os.path.join(REPO, "ros"))
        os.environ.update({k: env[k] for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOME", "ROS_LOG_DIR", "ROS_PACKAGE_PATH")})
        roscore = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                                   start_new_session=True)
        procs.append(roscore)
        import rosgraph
        wait_for("roscore up", lambda: rosgraph.is_master_online(), 60)
        log = open(os.path.join(tmp, "server.log"), "w+")
        server = subprocess.Popen([server_bin, "--db", os.path.join(tmp, "sonomap.db"), "--listen", "127.0.0.1:0"],
                                  stdout=log, stderr=subprocess.STDOUT)
        procs.append(server)

        def server_port():
            log.seek(0)
            for line in log.read().splitlines():
                if line.startswith("listening on http://127.0.0.1:"):
                    return int(line.rsplit(":", 1)[1])
            return None
        wait_for("the server listening", lambda: server_port() is not None, 60)
        http = "http://127.0.0.1:%d" % server_port()
        node_log = open(os.path.join(tmp, "node.log"), "w+")
        launch = subprocess.Popen(
            ["roslaunch", "sonomap_ros", "sonomap.launch", "agent:=" + agent, "array:=" + os.path.join(tmp, "array.json"),
             "map:=" + os.path.join(rec, "map.yaml"), "start_pose:=[%r, %r, %r]" % tuple(meta["start_pose"]),
             "scan_topics:=[/scan_front, /scan_back]", "odom_topic:=/odom", "audio_topic:=/audio",
             "audio_info_topic:=/audio_info", "frames_file:=" + os.path.join(tmp, "node.frames"),
             "server:=ws://127.0.0.1:%d" % server_port(), "site:=room", "robot:=ros-robot",
             "spool:=" + os.path.join(tmp, "spool.db"), "sources_period:=1.0"],
            env=env, stdout=node_log, stderr=subprocess.STDOUT, start_new_session=True)
        procs.append(launch)

        import rospy
        from geometry_msgs.msg import PoseStamped
        from visualization_msgs.msg import MarkerArray
        import recording_to_bag
        rospy.init_node("sonomap_test_publisher", anonymous=True, disable_signals=True)
        got = {"pose": 0, "doa": 0, "sources": 0}

        def count(name):
            def cb(msg):
                if name == "sources":
                    got[name] = max(got[name], sum(1 for m in msg.markers if m.type == m.SPHERE))
                else:
                    got[name] += 1
            return cb
        rospy.Subscriber("/sonomap/pose", PoseStamped, count("pose"))
        rospy.Subscriber("/sonomap/doa", MarkerArray, count("doa"))
        rospy.Subscriber("/sonomap/sources", MarkerArray, count("sources"))

        def stamped_from(start_at):
            offset_ns = int(start_at * 1e9) - meta["start_time_unix_ns"]
            return recording_to_bag.recording_messages(
                recording_to_bag.arguments([rec, "unused.bag", "--offset-ns", str(offset_ns)]))
        messages = stamped_from(time.time())
        publishers = {}
        for _, topic, msg in messages:
            if topic not in publishers:
                publishers[topic] = rospy.Publisher(topic, type(msg), queue_size=1000,
                                                    latch=topic in ("/tf_static", "/audio_info"))
        wait_for("the node subscribed to every topic",
                 lambda: all(p.get_num_connections() > 0 for p in publishers.values()) or launch.poll() is not None, 60)
        if launch.poll() is not None:
            node_log.seek(0)
            raise SystemExit("FAIL: the node stopped:\n" + node_log.read())
        # The recording's messages stamped as if captured from start_at on,
        # published then at their rates, as the robot's drivers would: the
        # stamps are the system clock's, as on a robot.
        start_at = time.time() + 5.0
        messages = stamped_from(start_at)
        if time.time() > start_at:
            raise SystemExit("FAIL: the messages took more than 5 s to make")
        # A driver publishes a sweep or an audio block once it has it all:
        # the audio at its last sample (its stamp is its first's).
        frame_bytes = 4 * meta["channels"]
        timed = sorted(((t.to_sec() + (len(m.audio.data) / frame_bytes / meta["fs"] if topic == "/audio" else 0.0), topic, m)
                        for t, topic, m in messages), key=lambda x: x[0])
        first = messages[0][0].to_sec()
        for t, topic, msg in timed:
            delay = start_at + (t - first) - time.time()
            if delay > 0:
                time.sleep(delay)
            publishers[topic].publish(msg)
        print("published %d messages over %.1f s" % (len(messages), messages[-1][0].to_sec() - first))
        wait_for("the site's sources as markers", lambda: got["sources"] > 0, 60)
        # Stopping the launch ends the stream; the agent writes its frames and closes its session.
        os.killpg(launch.pid, signal.SIGINT)
        launch.wait(timeout=120)
        node_log.seek(0)
        node_text = node_log.read()
        print(node_text[-3000:])

        problems = []
        if got["pose"] < 50 or got["doa"] < 50:
            problems.append("the node published %d poses and %d DoA marker arrays (expected 50 or more each)" % (got["pose"], got["doa"]))
        latency = [line for line in node_text.splitlines() if line.startswith("capture to acknowledgement: median ")]
        if not latency or latency[0].split()[4].startswith("-"):
            problems.append("no capture-to-acknowledgement latency, or a negative one: %s" % latency)
        if "stream: " not in node_text or " 0 dropped, 0 gaps" not in node_text:
            problems.append("the agent's stream summary is missing, or reports messages dropped or gaps")
        replay = sources_of(agent, os.path.join(tmp, "replay.frames"), os.path.join(tmp, "sources-replay"))
        node = sources_of(agent, os.path.join(tmp, "node.frames"), os.path.join(tmp, "sources-node"))
        compared = 0
        for engine, expected in replay.items():
            actual = node.get(engine, [])
            if len(actual) != len(expected):
                problems.append("%s: %d sources from the node, %d from the replay" % (engine, len(actual), len(expected)))
                continue
            for a, b in zip(actual, expected):
                d = ((a["x"] - b["x"]) ** 2 + (a["y"] - b["y"]) ** 2) ** 0.5
                compared += 1
                if d > 0.25:
                    problems.append("%s: %s is %.2f m from the replay's" % (engine, a["id"], d))
        if compared < 3:
            problems.append("only %d sources compared" % compared)
        # The site's map on the server, as REST answers it, against the replay's.
        for engine, expected in replay.items():
            site = json.loads(urllib.request.urlopen(http + "/api/v1/sites/room/sources?method=" + engine, timeout=60).read())
            if len(site) != len(expected):
                problems.append("REST %s: %d sources on the site, %d from the replay" % (engine, len(site), len(expected)))
                continue
            for a, b in zip(site, expected):
                d = ((a["x"] - b["x"]) ** 2 + (a["y"] - b["y"]) ** 2) ** 0.5
                if d > 0.25:
                    problems.append("REST %s: %s is %.2f m from the replay's" % (engine, a["id"], d))
        sessions = json.loads(urllib.request.urlopen(http + "/api/v1/sites/room/sessions", timeout=30).read())
        if not sessions or sessions[0].get("status") != "closed" or not sessions[0].get("frame_count"):
            problems.append("the server's session: %s" % json.dumps(sessions)[:400])
        print("poses %d, DoA arrays %d, source markers %d; %d sources compared with the replay's; session %s" % (
            got["pose"], got["doa"], got["sources"], compared, json.dumps(sessions[0]) if sessions else None))
        if problems:
            raise SystemExit("FAIL:\n  " + "\n  ".join(problems))
        print("ok")
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGINT) if p is not server else p.terminate()
                except (ProcessLookupError, PermissionError):
                    p.terminate()
                try:
                    p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    p.kill()
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
