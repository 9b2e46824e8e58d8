#!/usr/bin/python3
"""A Sonomap recording written as the ROS 1 bag a robot would record, with
ROS's own tooling (Debian's python3-rosbag and message packages), for the
bag import's tests (tests/integration/bag_import_test.cpp):

  /tf_static    tf2_msgs/TFMessage: base_link -> each laser's frame
  /odom         nav_msgs/Odometry at the recording's rate (or, with
                --odom-tf, /tf odom -> base_link)
  /scan_NAME    sensor_msgs/LaserScan per laser
  /audio        audio_common_msgs/AudioDataStamped, 1024 frames a message,
                stamped with its first sample's time
  /audio_info   audio_common_msgs/AudioInfo, once

nav_msgs and audio_common_msgs are not installable beside the project's
Boost 1.81, so their classes are generated from their definitions with genpy,
as rospy does for a topic it has no package for.

  recording_to_bag.py REC OUT.bag [--format F32LE|S16LE] [--full-scale PA]
      [--compression none|bz2|lz4] [--odom-tf] [--flip-laser] [--channels N]
      [--stamps-back] [--drop-audio K] [--no-audio] [--no-info] [--unindexed]
      [--cut FRACTION] [--map-topic] [--offset-ns N] [--stream]

Every sample, range and pose is written exactly as the recording holds it
(F32LE at --full-scale 1 is exact); --flip-laser mounts the first laser upside
down with its rays reversed, which sees the same world.
"""

import argparse
import array
import csv
import json
import math
import os
import struct
import sys

import genpy
import genpy.dynamic
import rosbag
import rospy
import geometry_msgs.msg as geometry
import std_msgs.msg as std
from sensor_msgs.msg import LaserScan
from tf2_msgs.msg import TFMessage
from geometry_msgs.msg import TransformStamped

SEPARATOR = "=" * 80


def section(name, cls):
    """The MSG: section of one type, its own text only."""
    return SEPARATOR + "\nMSG: " + name + "\n" + cls._full_text.split("\n" + SEPARATOR)[0] + "\n"


def odometry_class():
    text = open("/usr/share/nav_msgs/msg/Odometry.msg").read() + "\n"
    for name, cls in [("std_msgs/Header", std.Header), ("geometry_msgs/PoseWithCovariance", geometry.PoseWithCovariance),
                      ("geometry_msgs/Pose", geometry.Pose), ("geometry_msgs/Point", geometry.Point),
                      ("geometry_msgs/Quaternion", geometry.Quaternion),
                      ("geometry_msgs/TwistWithCovariance", geometry.TwistWithCovariance),
                      ("geometry_msgs/Twist", geometry.Twist), ("geometry_msgs/Vector3", geometry.Vector3)]:
        text += section(name, cls)
    return genpy.dynamic.generate_dynamic("nav_msgs/Odometry", text)["nav_msgs/Odometry"]


def occupancy_grid_class():
    text = open("/usr/share/nav_msgs/msg/OccupancyGrid.msg").read() + "\n"
    text += section("std_msgs/Header", std.Header)
    text += SEPARATOR + "\nMSG: nav_msgs/MapMetaData\n" + open("/usr/share/nav_msgs/msg/MapMetaData.msg").read() + "\n"
    for name, cls in [("geometry_msgs/Pose", geometry.Pose), ("geometry_msgs/Point", geometry.Point),
                      ("geometry_msgs/Quaternion", geometry.Quaternion)]:
        text += section(name, cls)
    return genpy.dynamic.generate_dynamic("nav_msgs/OccupancyGrid", text)["nav_msgs/OccupancyGrid"]


# audio_common_msgs (audio_common 0.3), as its .msg files define them.
AUDIO_DATA = "uint8[] data\n"
AUDIO_STAMPED = ("std_msgs/Header header\naudio_common_msgs/AudioData audio\n" + section("std_msgs/Header", std.Header) +
                 SEPARATOR + "\nMSG: audio_common_msgs/AudioData\n" + AUDIO_DATA)
AUDIO_INFO = ("# This message contains the audio meta data\n\n# Number of channels\nuint8 channels\n"
              "# Sampling rate [Hz]\nuint32 sample_rate\n# Audio format (e.g. S16LE)\nstring sample_format\n"
              "# Amount of audio data per second [bits/s]\nuint32 bitrate\n# Audio coding format (e.g. WAVE, MP3)\n"
              "string coding_format\n")


def read_wav_float(path):
    """(channels, rate, samples as array('f')) of a float32 WAV or RF64."""
    with open(path, "rb") as f:
        data = f.read()
    at, channels, rate, samples = 12, None, None, None
    while at + 8 <= len(data):
        tag, size = data[at:at + 4], struct.unpack_from("<I", data, at + 4)[0]
        if tag == b"fmt ":
            _, channels, rate = struct.unpack_from("<HHI", data, at + 8)
        elif tag == b"data":
            if size == 0xFFFFFFFF:
                size = len(data) - at - 8
            samples = array.array("f")
            samples.frombytes(data[at + 8:at + 8 + size])
        at += 8 + size + (size & 1)
    return channels, rate, samples


def stamp(start_ns, t_s):
    ns = start_ns + round(t_s * 1e9)
    return rospy.Time(ns // 1000000000, ns % 1000000000)


def arguments(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("recording")
    p.add_argument("out")
    p.add_argument("--format", default="F32LE", choices=["F32LE", "S16LE"])
    p.add_argument("--full-scale", type=float, default=1.0, help="Pa of a full-scale sample")
    p.add_argument("--compression", default="none", choices=["none", "bz2", "lz4"])
    p.add_argument("--odom-tf", action="store_true", help="odometry as /tf odom -> base_link")
    p.add_argument("--flip-laser", action="store_true", help="the first laser upside down, rays reversed")
    p.add_argument("--channels", type=int, default=0, help="write only the first N channels (a wrong array)")
    p.add_argument("--stamps-back", action="store_true", help="one laser sweep stamped before the one before it")
    p.add_argument("--drop-audio", type=int, default=0, help="leave out audio message K (from 1)")
    p.add_argument("--no-audio", action="store_true")
    p.add_argument("--no-info", action="store_true", help="no AudioInfo topic")
    p.add_argument("--map-topic", action="store_true", help="the prior map as /map (nav_msgs/OccupancyGrid)")
    p.add_argument("--unindexed", action="store_true", help="as rosbag record leaves a bag it did not close")
    p.add_argument("--cut", type=float, default=0.0, help="keep only this fraction of the file")
    p.add_argument("--offset-ns", type=int, default=0, help="add this to every stamp (to publish it now)")
    p.add_argument("--stream", action="store_true", help="write what the ROS node forwards (sonomap-ros-stream/1), not a bag")
    return p.parse_args(argv)


def recording_messages(a):
    """(receipt time, topic, message) of the recording, in time order."""
    meta = json.load(open(os.path.join(a.recording, "meta.json")))
    start_ns = meta["start_time_unix_ns"] + a.offset_ns
    channels, rate, samples = read_wav_float(os.path.join(a.recording, "audio.wav"))
    assert channels == meta["channels"] and rate == meta["fs"]
    Odometry = odometry_class()
    AudioDataStamped = genpy.dynamic.generate_dynamic("audio_common_msgs/AudioDataStamped", AUDIO_STAMPED)[
        "audio_common_msgs/AudioDataStamped"]
    AudioInfo = genpy.dynamic.generate_dynamic("audio_common_msgs/AudioInfo", AUDIO_INFO)["audio_common_msgs/AudioInfo"]

    # Every message with its stamp, written in time order as rosbag record would.
    messages = []
    tf = TFMessage()
    for i, l in enumerate(meta["lasers"]):
        t = TransformStamped()
        t.header.stamp = stamp(start_ns, 0)
        t.header.frame_id = "base_link"
        t.child_frame_id = "laser_" + l["name"]
        t.transform.translation.x, t.transform.translation.y = l["pose"][0], l["pose"][1]
        t.transform.translation.z = l["height"]
        yaw = math.radians(l["pose"][2])
        if a.flip_laser and i == 0:  # roll 180 degrees: its angles turn clockwise
            t.transform.rotation.x, t.transform.rotation.y = math.cos(yaw / 2), math.sin(yaw / 2)
            t.transform.rotation.z, t.transform.rotation.w = 0.0, 0.0
        else:
            t.transform.rotation.z, t.transform.rotation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        tf.transforms.append(t)
    messages.append((stamp(start_ns, 0), "/tf_static", tf))

    with open(os.path.join(a.recording, "odometry.csv")) as f:
        for row in csv.DictReader(f):
            t_s, x, y, theta = float(row["t"]), float(row["x"]), float(row["y"]), float(row["theta"])
            if a.odom_tf:
                msg = TFMessage()
                tr = TransformStamped()
                tr.header.stamp, tr.header.frame_id, tr.child_frame_id = stamp(start_ns, t_s), "odom", "base_link"
                tr.transform.translation.x, tr.transform.translation.y = x, y
                tr.transform.rotation.z, tr.transform.rotation.w = math.sin(theta / 2), math.cos(theta / 2)
                msg.transforms.append(tr)
                messages.append((stamp(start_ns, t_s), "/tf", msg))
            else:
                msg = Odometry()
                msg.header.stamp, msg.header.frame_id, msg.child_frame_id = stamp(start_ns, t_s), "odom", "base_link"
                msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
                msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(theta / 2), math.cos(theta / 2)
                messages.append((msg.header.stamp, "/odom", msg))

    for i, l in enumerate(meta["lasers"]):
        fov = math.radians(l["fov_deg"])
        rays = l["rays"]
        with open(os.path.join(a.recording, l["file"])) as f:
            reader = csv.reader(f)
            next(reader)
            for k, row in enumerate(reader):
                msg = LaserScan()
                received = msg.header.stamp = stamp(start_ns, float(row[0]))
                if a.stamps_back and i == 0 and k == 20:  # received in order, stamped 0.3 s back
                    msg.header.stamp = stamp(start_ns, float(row[0]) - 0.3)
                msg.header.frame_id = "laser_" + l["name"]
                msg.angle_min, msg.angle_max = -fov / 2, fov / 2
                msg.angle_increment = fov / (rays - 1)
                msg.range_min, msg.range_max = 0.0, l["max_range"]
                ranges = [float(r) for r in row[1:]]
                if a.flip_laser and i == 0:
                    ranges.reverse()
                msg.ranges = ranges
                messages.append((received, "/scan_" + l["name"], msg))

    keep = a.channels or channels
    frames = len(samples) // channels
    if not a.no_audio:
        if not a.no_info:
            info = AudioInfo(channels=keep, sample_rate=rate, sample_format=a.format, bitrate=0, coding_format="wave")
            messages.append((stamp(start_ns, 0), "/audio_info", info))
        block = 1024
        for k, first in enumerate(range(0, frames, block)):
            n = min(block, frames - first)
            chunk = samples[first * channels:(first + n) * channels]
            if keep != channels:
                chunk = array.array("f", [chunk[j * channels + c] for j in range(n) for c in range(keep)])
            scaled = [v / a.full_scale for v in chunk] if a.full_scale != 1.0 else chunk
            if a.format == "F32LE":
                data = array.array("f", scaled).tobytes()
            else:
                data = array.array("h", [max(-32768, min(32767, round(v * 32768))) for v in scaled]).tobytes()
            if a.drop_audio == k + 1:
                continue
            msg = AudioDataStamped()
            msg.header.stamp = stamp(start_ns, first / rate)
            msg.audio.data = data
            messages.append((msg.header.stamp, "/audio", msg))

    if a.map_topic:
        OccupancyGrid = occupancy_grid_class()
        grid = OccupancyGrid()
        # The cells as map_server publishes them, from map.pgm and map.yaml.
        yaml_text = open(os.path.join(a.recording, "map.yaml")).read()
        fields = dict(line.split(":", 1) for line in yaml_text.splitlines() if ":" in line)
        resolution = float(fields["resolution"])
        origin = [float(v) for v in fields["origin"].strip().strip("[]").split(",")]
        negate = int(fields.get("negate", "0"))
        occupied, free = float(fields["occupied_thresh"]), float(fields["free_thresh"])
        pgm = open(os.path.join(a.recording, fields["image"].strip()), "rb").read()
        parts = pgm.split(maxsplit=4)
        width, height, depth = int(parts[1]), int(parts[2]), int(parts[3])
        pixels = parts[4][-width * height:]
        cells = []
        for row in range(height - 1, -1, -1):  # PGM rows top-down, the grid's bottom-up
            for col in range(width):
                v = pixels[row * width + col] / depth
                p = v if negate else 1 - v
                cells.append(100 if p > occupied else 0 if p < free else -1)
        grid.header.stamp, grid.header.frame_id = stamp(start_ns, 0), "map"
        grid.info.resolution, grid.info.width, grid.info.height = resolution, width, height
        grid.info.origin.position.x, grid.info.origin.position.y = origin[0], origin[1]
        grid.info.origin.orientation.w = 1.0
        grid.data = cells
        messages.append((stamp(start_ns, 0), "/map", grid))

    messages.sort(key=lambda m: m[0])
    return messages


def write_stream(messages, out):
    """The messages as the ROS node forwards them (sonomap-ros-stream/1)."""
    import io
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.realpath(__file__)), "..", "..", "ros", "sonomap_ros", "src"))
    from sonomap_ros.stream import StreamWriter
    with open(out, "wb") as f:
        w = StreamWriter(f)
        for t, topic, msg in messages:
            buf = io.BytesIO()
            msg.serialize(buf)
            w.write(topic, msg._type, msg._full_text, msg._md5sum, t.to_nsec(), buf.getvalue())


def main():
    a = arguments()
    messages = recording_messages(a)
    if a.stream:
        write_stream(messages, a.out)
        return
    with rosbag.Bag(a.out, "w", compression=a.compression) as bag:
        for t, topic, msg in messages:
            bag.write(topic, msg, t)

    if a.unindexed:  # rosbag record's header until it closes: index_pos 0, no index after the chunks
        with rosbag.Bag(a.out) as bag:
            index_pos = bag._index_data_pos
        with open(a.out, "r+b") as f:
            head = f.read(4096)
            at = head.index(b"index_pos=") + len(b"index_pos=")
            f.seek(at)
            f.write(struct.pack("<Q", 0))
            f.truncate(index_pos)
    if a.cut:
        size = os.path.getsize(a.out)
        with open(a.out, "r+b") as f:
            f.truncate(int(size * a.cut))


if __name__ == "__main__":
    main()
