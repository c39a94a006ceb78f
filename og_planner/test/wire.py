"""Serialized messages as a raw subscription delivers them (for tests that write bags by hand).

``rclpy.serialization.serialize_message`` returns Fast CDR's buffer, whose length is the size
*estimate* of the type: it can carry up to 16 uninitialized bytes after the message (seen for
``PlanningProblem``), which rosbags refuses ("CDR message size mismatch", it allows 3 bytes of
padding). A raw subscription, and so rosbag2 and our recorder, deliver the message's own length
rounded up to 4 bytes. :func:`wire_bytes` cuts the buffer to that length: the message's end as
rosbags' deserializer finds it.
"""
from rclpy import serialization

from og_planner.bag.interfaces import project_typestore

_STORE = project_typestore()


def wire_bytes(msg) -> bytes:
    """CDR bytes of ``msg`` (a generated rclpy message) as a raw subscription delivers them."""
    data = bytes(serialization.serialize_message(msg))
    module = type(msg).__module__.split('.')  # e.g. og_interfaces_msgs.msg._landmark
    typename = f'{module[0]}/{module[1]}/{type(msg).__name__}'
    msgdef = _STORE.get_msgdef(typename)
    _, pos = msgdef.deserialize_cdr_le(data[4:], 0, msgdef.cls, _STORE)
    end = 4 + pos
    return data[:end + (-end) % 4]
