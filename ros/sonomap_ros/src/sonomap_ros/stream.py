"""The node's side of sonomap-ros-stream/1 (robot_agent/bag/ros_stream.h):
ROS messages, as serialised on the wire, written as bag 2.0 records into the
agent's stdin. A connection record precedes each topic's first message.
Standard library only, so that a test can write a stream without ROS."""

import struct
import threading

MAGIC = b"#SONOMAP-ROS-STREAM/1\n"


def _field(name, value):
    data = name.encode() + b"=" + value
    return struct.pack("<I", len(data)) + data


def _record(header_fields, data):
    header = b"".join(_field(n, v) for n, v in header_fields)
    return struct.pack("<I", len(header)) + header + struct.pack("<I", len(data)) + data


class StreamWriter:
    """Writes messages to a binary file object (the agent's stdin). Safe to
    call from several rospy callback threads: each record is written whole."""

    def __init__(self, out):
        self._out = out
        self._lock = threading.Lock()
        self._connections = {}  # topic -> id
        self._out.write(MAGIC)

    def write(self, topic, msg_type, definition, md5sum, receipt_ns, data):
        with self._lock:
            conn = self._connections.get(topic)
            chunks = []
            if conn is None:
                conn = self._connections[topic] = len(self._connections)
                connection_header = b"".join([
                    _field("topic", topic.encode()), _field("type", msg_type.encode()),
                    _field("md5sum", md5sum.encode()), _field("message_definition", definition.encode())])
                chunks.append(_record([("op", b"\x07"), ("conn", struct.pack("<I", conn)), ("topic", topic.encode())],
                                      connection_header))
            chunks.append(_record([("op", b"\x02"), ("conn", struct.pack("<I", conn)),
                                   ("time", struct.pack("<II", receipt_ns // 1000000000, receipt_ns % 1000000000))], data))
            self._out.write(b"".join(chunks))
            self._out.flush()

    def close(self):
        with self._lock:
            self._out.close()
