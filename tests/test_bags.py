"""ROS bags written with rosbags' own writers (ROS 2 .mcap and .db3, ROS 1 .bag): JointState
read by joint name with time from the header stamps, the topic rules, the log checks on
bags, WrenchStamped as an F/T sensor, and the commands reading bags unchanged."""
import json
import subprocess
import sys

import numpy as np
import pytest

from fditk.errors import LogFormatError
from fditk.io import log_joints, read_robot_log
from fditk.io.bags import bag_topics, read_bag_wrench, wrench_on_log

T0 = 1_700_000_000                     # Unix seconds of the first stamp
JOINTS = ["joint1", "joint2"]


def _data(n=300, seed=0):
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    q = np.column_stack([np.sin(k * 1e-2), np.cos(k * 2e-2)])
    return k, q, rng.normal(size=(n, 2)), rng.normal(size=(n, 2))


def _stamp(T, k, step_ns=1_000_000):
    ns = k * step_ns
    return T(sec=T0 + ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def write_bag(path, kind="mcap", n=300, topics=("/joint_states",), shuffle=True,
              wrench=None, stamps=None, drop_joint_at=None, seed=0):
    """A bag of JointState messages (2R joints and a gripper, names in a varying order)."""
    from rosbags.typesys import Stores, get_typestore

    ros1 = kind == "bag"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    JS, H = ts.types["sensor_msgs/msg/JointState"], ts.types["std_msgs/msg/Header"]
    T = ts.types["builtin_interfaces/msg/Time"]
    k, q, dq, tau = _data(n, seed)
    rng = np.random.default_rng(1)
    if ros1:
        from rosbags.rosbag1 import Writer
        w = Writer(path)
        ser = ts.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer
        w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP if kind == "mcap"
                   else StoragePlugin.SQLITE3)
        ser = ts.serialize_cdr
    with w:
        conns = [w.add_connection(t, JS.__msgtype__, typestore=ts) for t in topics]
        if wrench:
            WS = ts.types["geometry_msgs/msg/WrenchStamped"]
            V3, Wr = ts.types["geometry_msgs/msg/Vector3"], ts.types["geometry_msgs/msg/Wrench"]
            cw = w.add_connection(wrench, WS.__msgtype__, typestore=ts)
        for i in k:
            names = JOINTS + ["gripper"]
            pos = list(q[i]) + [0.01]
            vel = list(dq[i]) + [0.0]
            eff = list(tau[i]) + [0.5]
            order = rng.permutation(3) if shuffle else np.arange(3)
            if drop_joint_at is not None and i == drop_joint_at:
                order = order[order != 1]
            hdr = dict(stamp=_stamp(T, int(stamps[i]) if stamps is not None else i),
                       frame_id="")
            if ros1:
                hdr["seq"] = int(i)
            msg = JS(header=H(**hdr), name=[names[j] for j in order],
                     position=np.array([pos[j] for j in order]),
                     velocity=np.array([vel[j] for j in order]),
                     effort=np.array([eff[j] for j in order]))
            for c in conns:
                w.write(c, (T0 + int(i)) * 10 ** 9, ser(msg, JS.__msgtype__))
            if wrench:
                f = V3(x=float(i), y=2.0, z=-1.0)
                m = V3(x=0.1, y=0.0, z=float(i) / 10)
                wm = WS(header=H(**hdr), wrench=Wr(force=f, torque=m))
                w.write(cw, (T0 + int(i)) * 10 ** 9, ser(wm, WS.__msgtype__))
    return path


@pytest.mark.parametrize("kind", ["mcap", "db3", "bag"])
def test_joint_states_matched_by_name_with_header_time(tmp_path, kind):
    path = write_bag(tmp_path / ("run.bag" if kind == "bag" else f"run_{kind}"), kind)
    if kind != "bag":                  # the storage file itself, as well as the bag folder
        path = next(path.glob(f"*.{kind}"))
    k, q, dq, tau = _data()
    log = read_robot_log(path, JOINTS)
    np.testing.assert_allclose(log.t, k * 1e-3, atol=1e-12)
    assert log.start_time == T0
    np.testing.assert_array_equal(log.q, q)
    np.testing.assert_array_equal(log.dq, dq)
    np.testing.assert_array_equal(log.tau, tau)
    # every joint of the first message; extra joints kept as columns
    full = read_robot_log(path)
    assert full.joints[:0] == [] and set(full.joints) == {"joint1", "joint2", "gripper"}
    assert set(log_joints(path)) == {"joint1", "joint2", "gripper"}
    np.testing.assert_array_equal(log.extra["q_gripper"], 0.01)


def test_topic_rules(tmp_path):
    two = write_bag(tmp_path / "two", topics=("/arm/joint_states", "/joint_states"))
    with pytest.raises(LogFormatError, match=r"2 sensor_msgs/msg/JointState topics "
                       r"\(/arm/joint_states, /joint_states\); pick one with --topic"):
        read_robot_log(two)
    assert read_robot_log(two, topic="/arm/joint_states").n_samples == 300
    with pytest.raises(LogFormatError, match=r"no topic '/js'; its sensor_msgs/msg/JointState "
                       r"topics are \['/arm/joint_states', '/joint_states'\]"):
        read_robot_log(two, topic="/js")
    ft = write_bag(tmp_path / "ft", wrench="/ft")
    with pytest.raises(LogFormatError, match="topic '/ft' holds geometry_msgs/msg/WrenchStamped"):
        read_robot_log(ft, topic="/ft")
    assert bag_topics(ft) == {"/joint_states": "sensor_msgs/msg/JointState",
                              "/ft": "geometry_msgs/msg/WrenchStamped"}
    with pytest.raises(LogFormatError, match="a topic .* names a stream of a ROS bag"):
        csv = tmp_path / "a.csv"
        csv.write_text("t,q_a,dq_a,tau_a\n0,0,0,0\n0.001,0,0,0\n")
        read_robot_log(csv, topic="/joint_states")


def test_bag_checks_are_the_log_checks(tmp_path):
    n = 300
    back = np.arange(n)
    back[100] = 98                                       # a stamp going back
    with pytest.raises(LogFormatError, match=r"topic /joint_states, message 101, column 't': "
                       "time must be strictly increasing"):
        read_robot_log(write_bag(tmp_path / "back", stamps=back))
    gap = np.arange(n)
    gap[200:] += 5000                                    # 5 s without messages
    with pytest.raises(LogFormatError, match=r"message 201: a gap of 5.001 s in the recording"):
        read_robot_log(write_bag(tmp_path / "gap", stamps=gap))
    with pytest.raises(LogFormatError, match=r"message 51: no joint\(s\) \['joint2'\]"):
        read_robot_log(write_bag(tmp_path / "drop", drop_joint_at=50))
    (tmp_path / "junk.bag").write_bytes(b"not a bag at all")
    with pytest.raises(LogFormatError, match="junk.bag: not a readable ROS bag"):
        read_robot_log(tmp_path / "junk.bag")
    with pytest.raises(LogFormatError, match="no such file"):
        read_robot_log(tmp_path / "none.mcap")


def test_wrench_stamped_as_ft_sensor(tmp_path):
    path = write_bag(tmp_path / "ft.bag", "bag", n=50, wrench="/ft_sensor/wrench")
    w = read_bag_wrench(path)
    assert w.topic == "/ft_sensor/wrench" and w.start_time == T0
    np.testing.assert_allclose(w.t, np.arange(50) * 1e-3, atol=1e-12)
    np.testing.assert_array_equal(w.force[:, 0], np.arange(50))
    np.testing.assert_array_equal(w.force[:, 1:], [[2.0, -1.0]] * 50)
    np.testing.assert_allclose(w.torque[:, 2], np.arange(50) / 10)
    np.testing.assert_allclose(w.at([0.0105])[0], [10.5, 2, -1, 0.1, 0, 1.05])
    with pytest.raises(LogFormatError, match="no geometry_msgs/msg/WrenchStamped topic"):
        read_bag_wrench(write_bag(tmp_path / "none", n=5))
    # on the samples of the JointState log of the same bag (one clock)
    log = read_robot_log(path, JOINTS)
    np.testing.assert_allclose(wrench_on_log(path, log)[:, 0], np.arange(50), atol=1e-9)
    log.start_time = None
    with pytest.raises(LogFormatError, match="has no start time"):
        wrench_on_log(path, log)


@pytest.mark.slow
def test_residual_command_reads_a_bag_as_the_csv(tmp_path):
    """`fditk residual` on a bag gives the numbers it gives on the same log as CSV."""
    import fditk
    from fditk.io.arrow import write_robot_log

    path = write_bag(tmp_path / "run", "mcap", n=400)
    csv = write_robot_log(tmp_path / "run.csv", read_robot_log(path, JOINTS))
    out = {}
    for name, src in (("bag", path), ("csv", csv)):
        p = subprocess.run([sys.executable, "-m", "fditk.cli", "residual", str(src), "--robot",
                            "planar_2r", "--json", str(tmp_path / f"{name}.json")],
                           capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
        out[name] = json.loads((tmp_path / f"{name}.json").read_text())
    assert out["bag"]["residual_rms"] == out["csv"]["residual_rms"]
    log = read_robot_log(path, JOINTS)
    r = fditk.MomentumResidual(fditk.load_robot("planar_2r")).run(log.t, log.q, log.dq, log.tau)
    assert out["bag"]["residual_rms"]["joint2"] == pytest.approx(
        float(np.sqrt(np.mean(r[:, 1] ** 2))), rel=1e-9)


def _damaged_copy(src, dst, damage):
    """``dst``: the messages of the bag ``src`` with ``damage(i, raw)`` applied to each."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    with AnyReader([src]) as r:
        msgs = [(c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in r.messages()]
    with Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = {}
        for i, (topic, typ, t, raw) in enumerate(msgs):
            if topic not in conn:
                conn[topic] = w.add_connection(topic, typ, typestore=ts)
            w.write(conn[topic], t, damage(i, raw))
    return dst


@pytest.mark.parametrize("damage, match", [
    (lambda i, raw: raw[:13] if i == 3 else raw, r"message 4: damaged message data"),
    (lambda i, raw: raw[:12] + b"\xff\xff\xff\x7f" + raw[16:] if i == 7 else raw,
     r"message 8: damaged message data"),
])
def test_damaged_message_data_is_named(tmp_path, damage, match):
    """Opening a bag is not enough: a message whose bytes are damaged is refused naming the
    topic and the message, through the API and the command (exit 2, no traceback)."""
    import hashlib

    good = write_bag(tmp_path / "good.mcap", n=40, shuffle=False)
    bad = _damaged_copy(good, tmp_path / "bad", damage)
    files = sorted(p for p in bad.rglob("*") if p.is_file())
    before = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in files}
    with pytest.raises(LogFormatError, match=r"topic /joint_states, " + match):
        read_robot_log(bad)
    p = subprocess.run([sys.executable, "-m", "fditk.cli", "residual", bad, "--robot",
                        "planar_2r", "--json", tmp_path / "r.json"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "damaged message data" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr and not (tmp_path / "r.json").exists()
    assert {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in files} == before
