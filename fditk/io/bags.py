"""ROS bags: ``sensor_msgs/JointState`` as a robot log, ``geometry_msgs/WrenchStamped`` as an
F/T sensor, from ROS 2 bags (``.db3``, ``.mcap`` or their folder) and ROS 1 ``.bag`` files.

Read with `rosbags <https://gitlab.com/ternaris/rosbags>`_ (pure Python, no ROS install).
Time comes from the messages' header stamps, counted from the first one
(``start_time``, Unix seconds); joints are matched by name in every message, in the order
of the first message.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fditk.errors import LogFormatError

__all__ = ["JOINT_STATE", "WRENCH", "bag_topics", "bag_joint_names", "read_bag_table",
           "read_bag_wrench", "wrench_on_log", "WrenchLog"]

log = logging.getLogger("fditk")

#: The message types read (rosbags' names; ROS 1 ``sensor_msgs/JointState`` is the same).
JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH = "geometry_msgs/msg/WrenchStamped"


def _open(path: Path):
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:                                   # pragma: no cover - a dependency
        raise LogFormatError(f"{path}: reading ROS bags needs the package rosbags "
                             "(pip install rosbags)") from None
    if not path.exists():
        raise LogFormatError(f"{path}: no such file")
    reader = AnyReader([path])
    try:
        reader.open()
    except Exception as exc:                 # rosbags raises its own errors for bad bags
        raise LogFormatError(f"{path}: not a readable ROS bag ({type(exc).__name__}: {exc}); "
                             "a ROS 1 .bag, a ROS 2 .db3/.mcap file or bag folder") from None
    return reader


def bag_topics(path) -> dict:
    """``{topic: message type}`` of a bag."""
    path = Path(path)
    reader = _open(path)
    try:
        return {c.topic: c.msgtype for c in reader.connections}
    finally:
        reader.close()


def _connections(reader, path, msgtype, topic, what):
    """The connections of ``topic`` (default: the only topic of ``msgtype``)."""
    topics = {c.topic: c.msgtype for c in reader.connections}
    cands = sorted(t for t, m in topics.items() if m == msgtype)
    if topic is None:
        if not cands:
            raise LogFormatError(f"{path}: no {msgtype} topic ({what}); the bag has "
                                 f"{', '.join(f'{t} ({m})' for t, m in sorted(topics.items()))}"
                                 if topics else f"{path}: the bag has no topics")
        if len(cands) > 1:
            raise LogFormatError(f"{path}: {len(cands)} {msgtype} topics ({', '.join(cands)}); "
                                 "pick one with --topic (or make a log of one: fditk "
                                 "convert BAG log.parquet --topic TOPIC)")
        topic = cands[0]
    elif topic not in topics:
        raise LogFormatError(f"{path}: no topic {topic!r}; its {msgtype} topics are "
                             f"{cands or 'none'}")
    elif topics[topic] != msgtype:
        raise LogFormatError(f"{path}: topic {topic!r} holds {topics[topic]}, not {msgtype}; "
                             f"its {msgtype} topics are {cands or 'none'}")
    return topic, [c for c in reader.connections if c.topic == topic]


def _stamps(path, topic, ns, recv):
    """Seconds from the first header stamp (int nanoseconds in), and that stamp in s."""
    ns = np.asarray(ns, dtype=np.int64)
    if ns.size and not ns.any():
        log.warning("%s: every header stamp on %s is zero; using the bag's record times",
                    path, topic)
        ns = np.asarray(recv, dtype=np.int64)
    if not ns.size:
        raise LogFormatError(f"{path}: topic {topic} has no messages")
    return (ns - ns[0]) * 1e-9, float(ns[0]) * 1e-9


def _messages(reader, conns, path=None):
    """``(record time, message)`` of ``conns``; a message (or a chunk of the file) that
    cannot be read raises :class:`LogFormatError` naming the topic and the message."""
    it = iter(reader.messages(connections=conns))
    k = 0
    while True:
        k += 1
        try:
            conn, stamp, raw = next(it)
        except StopIteration:
            return
        except Exception as exc:             # rosbags raises its own errors for bad data
            raise LogFormatError(f"{path}: the bag is damaged after {k - 1} message(s) "
                                 f"({type(exc).__name__}: {exc}); record it again or cut "
                                 "the damaged part off") from None
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as exc:
            raise LogFormatError(f"{path}, topic {conn.topic}, message {k}: damaged message "
                                 f"data ({type(exc).__name__}: {exc}); record it again or "
                                 "cut the damaged part off") from None
        yield stamp, msg


def _joint_state_columns(path, topic=None, first_only=False):
    path = Path(path)
    reader = _open(path)
    try:
        topic, conns = _connections(reader, path, JOINT_STATE, topic, "joint positions, "
                                    "velocities and efforts")
        joints, rows, ns, recv = None, [], [], []
        for k, (stamp, m) in enumerate(_messages(reader, conns, path)):
            names = list(m.name)
            if joints is None:
                joints = names
                if not joints:
                    raise LogFormatError(f"{path}, topic {topic}, message 1: no joint names")
                if first_only:
                    return topic, joints, None, None
            where = f"{path}, topic {topic}, message {k + 1}"
            pos = {n: i for i, n in enumerate(names)}
            missing = [j for j in joints if j not in pos]
            if missing:
                raise LogFormatError(f"{where}: no joint(s) {missing} (the first message has "
                                     f"{joints}); record the arm's joints on a topic of their "
                                     "own and pick it with --topic")
            idx = [pos[j] for j in joints]
            vals = []
            for field in ("position", "velocity", "effort"):
                v = np.asarray(getattr(m, field), dtype=float)
                if v.size != len(names):
                    raise LogFormatError(f"{where}: {v.size} {field} values for {len(names)} "
                                         f"joints; fditk needs position, velocity and effort of "
                                         "every joint in every message")
                vals.append(v[idx])
            rows.append(np.concatenate(vals))
            ns.append(int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec))
            recv.append(stamp)
        if joints is None:
            raise LogFormatError(f"{path}: topic {topic} has no messages")
        t, start = _stamps(path, topic, ns, recv)
        return topic, joints, np.array(rows).reshape(len(rows), 3 * len(joints)), (t, start)
    finally:
        reader.close()


def bag_joint_names(path, topic=None) -> list:
    """Joint names of the JointState ``topic`` (default: the bag's only one)."""
    return _joint_state_columns(path, topic, first_only=True)[1]


def read_bag_table(path, topic=None):
    """The JointState topic of a bag as log columns ``t, q_<j>, dq_<j>, tau_<j>``.

    Parameters
    ----------
    path : path
        ROS 1 ``.bag``, ROS 2 ``.db3`` / ``.mcap`` file or bag folder.
    topic : str, optional
        Default: the bag's only ``sensor_msgs/JointState`` topic.

    Raises
    ------
    LogFormatError
        Not a bag; no, or several (without ``topic``), JointState topics (the candidates
        listed); a message without one of the joints or without velocities or efforts.
    """
    from fditk.io.table import Table

    topic, joints, data, (t, start) = _joint_state_columns(path, topic)
    nj = len(joints)
    header = ["t"] + [f"{k}_{j}" for k in ("q", "dq", "tau") for j in joints]
    cols = [t] + [np.ascontiguousarray(data[:, i]) for i in range(3 * nj)]
    tab = Table(Path(path), header, cols, "bag", start)
    tab.where = lambda k: f"topic {topic}, message {k + 1}"
    return tab


@dataclass
class WrenchLog:
    """An F/T sensor's ``geometry_msgs/WrenchStamped`` messages.

    Attributes
    ----------
    t : (n,) array, s
        From the first header stamp.
    force : (n, 3) array, N
    torque : (n, 3) array, N m
    frame_id : str
        The sensor frame of the first message.
    start_time : float, s
        Unix time of the first header stamp.
    topic, path : str
    """

    t: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    frame_id: str
    start_time: float
    topic: str
    path: str

    def at(self, t):
        """Force and torque linearly interpolated at times ``t`` (s, the same clock):
        ``(len(t), 6)`` array ``[Fx, Fy, Fz, Mx, My, Mz]``."""
        w = np.column_stack([self.force, self.torque])
        return np.column_stack([np.interp(t, self.t, w[:, i]) for i in range(6)])


def read_bag_wrench(path, topic=None) -> WrenchLog:
    """The ``geometry_msgs/WrenchStamped`` topic of a bag (default: its only one).

    Raises
    ------
    LogFormatError
        As :func:`read_bag_table`; also non-finite values and times that do not increase.
    """
    path = Path(path)
    reader = _open(path)
    try:
        topic, conns = _connections(reader, path, WRENCH, topic, "an F/T sensor")
        f, m, ns, recv, frame = [], [], [], [], None
        for stamp, msg in _messages(reader, conns, path):
            w = msg.wrench
            f.append([w.force.x, w.force.y, w.force.z])
            m.append([w.torque.x, w.torque.y, w.torque.z])
            ns.append(int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec))
            recv.append(stamp)
            frame = msg.header.frame_id if frame is None else frame
    finally:
        reader.close()
    t, start = _stamps(path, topic, ns, recv)
    f, m = np.array(f, float).reshape(-1, 3), np.array(m, float).reshape(-1, 3)
    bad = ~np.isfinite(np.column_stack([f, m])).all(axis=1)
    if bad.any():
        raise LogFormatError(f"{path}, topic {topic}, message {int(np.argmax(bad)) + 1}: a "
                             "force or torque is NaN or infinite")
    d = np.diff(t)
    if np.any(d <= 0):
        k = int(np.argmax(d <= 0)) + 1
        raise LogFormatError(f"{path}, topic {topic}, message {k + 1}: header stamps must "
                             f"strictly increase, but t={t[k]!r} follows t={t[k - 1]!r}")
    return WrenchLog(t, f, m, frame or "", start, topic, str(path))


def wrench_on_log(path, log, topic=None) -> np.ndarray:
    """The F/T sensor of a bag at the samples of a robot log read from the same bag (or any
    log with a ``start_time`` on the same clock): ``(n, 6)`` array ``[Fx, Fy, Fz, Mx, My,
    Mz]`` (N, N m), linearly interpolated.

    Raises
    ------
    LogFormatError
        The log has no ``start_time`` (its clock cannot be matched), or its samples lie
        outside the sensor's recording.
    """
    w = read_bag_wrench(path, topic)
    if log.start_time is None:
        raise LogFormatError(f"{log.path}: the log has no start time, so its samples cannot "
                             f"be matched with the F/T messages of {path}; read both from "
                             "the bag (or a Parquet file converted from it)")
    t = log.t + (log.start_time - w.start_time)
    if t[0] < w.t[0] - 1e-9 or t[-1] > w.t[-1] + 1e-9:
        raise LogFormatError(f"{path}, topic {w.topic}: the F/T messages span "
                             f"{w.t[0]:g}..{w.t[-1]:g} s, the log {t[0]:g}..{t[-1]:g} s on "
                             "the F/T clock; record both over the same time")
    return w.at(t)
