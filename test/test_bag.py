"""Bag writer/reader/repair (no ROS graph): format, QoS metadata, SIGKILL recovery."""
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import yaml

from flightwind_ros.bag.reader import messages_by_topic, read_messages, topic_summary
from flightwind_ros.bag.repair import is_finalised, needs_repair, repair_bag
from flightwind_ros.bag.writer import BagWriter, _typestore, message_definition


def _imu_bytes(i: int) -> bytes:
    ts = _typestore()
    T = ts.types
    m = T["sensor_msgs/msg/Imu"](
        T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](i // 1000, (i % 1000) * 1_000_000), "base_link"),
        T["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0), np.zeros(9),
        T["geometry_msgs/msg/Vector3"](0.0, 0.0, float(i)), np.zeros(9),
        T["geometry_msgs/msg/Vector3"](0.0, 0.0, 9.81), np.zeros(9))
    return bytes(ts.serialize_cdr(m, "sensor_msgs/msg/Imu"))


def _string_bytes(text: str) -> bytes:
    ts = _typestore()
    return bytes(ts.serialize_cdr(ts.types["std_msgs/msg/String"](text), "std_msgs/msg/String"))


LATCHED = {"durability": "transient_local", "depth": 1}


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_round_trip_rosbags_and_mcap_ros2(tmp_path, compression):
    bag = tmp_path / "bag"
    with BagWriter(bag, compression=compression) as w:
        w.add_topic("/quad/imu", "sensor_msgs/Imu")
        w.add_topic("/flightwind/run_info", "std_msgs/msg/String", [LATCHED])
        w.write("/flightwind/run_info", _string_bytes('{"seed": 7}'), 0)
        for i in range(300):
            w.write("/quad/imu", _imu_bytes(i), 1_000_000 * i + 1)
    # rosbags AnyReader
    got = messages_by_topic(bag)
    assert len(got["/quad/imu"]) == 300
    assert [m.angular_velocity.z for _, m in got["/quad/imu"]] == [float(i) for i in range(300)]
    assert got["/flightwind/run_info"][0][1].data == '{"seed": 7}'
    # mcap_ros2 decodes with the ros2msg schema stored in the file (no typestore involved)
    from mcap_ros2.reader import read_ros2_messages

    msgs = [m for m in read_ros2_messages(str(bag / "bag_0.mcap")) if m.channel.topic == "/quad/imu"]
    assert len(msgs) == 300 and msgs[123].ros_msg.angular_velocity.z == 123.0
    assert msgs[5].schema.encoding == "ros2msg" and "MSG: std_msgs/Header" in msgs[5].schema.data.decode()
    # metadata.yaml v9, mcap storage, QoS and type hash recorded
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == 301
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    run_info_qos = topics["/flightwind/run_info"]["topic_metadata"]["offered_qos_profiles"][0]
    assert run_info_qos["durability"] == "transient_local"
    assert topics["/quad/imu"]["topic_metadata"]["type_description_hash"] == message_definition("sensor_msgs/msg/Imu")[1]
    summary = topic_summary(bag)
    assert summary["/flightwind/run_info"]["qos"][0].durability.name == "TRANSIENT_LOCAL"
    assert not needs_repair(bag)


def test_chunks_close_on_time(tmp_path):
    w = BagWriter(tmp_path / "b", chunk_interval_s=0.05)
    w.add_topic("/x", "std_msgs/msg/String")
    w.write("/x", _string_bytes("a"), 1)
    assert w.chunks_closed == 0
    time.sleep(0.06)
    w.poll()  # no new message: the timer alone closes the chunk
    assert w.chunks_closed == 1
    w.close()


KILLED_WRITER = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {test_dir!r})
    from test_bag import _imu_bytes
    from flightwind_ros.bag.writer import BagWriter
    w = BagWriter({bag!r}, chunk_interval_s=0.1)
    w.add_topic("/quad/imu", "sensor_msgs/msg/Imu")
    i = 0
    while True:
        before = w.chunks_closed
        w.poll()
        if w.chunks_closed != before:
            print("flushed", i, flush=True)   # every message before number i is on disk
        w.write("/quad/imu", _imu_bytes(i), 1_000_000 * i + 1)
        i += 1
        if w.chunks_closed != before:
            print("flushed", i - 1, flush=True)   # write() closed the chunk holding messages < i - 1
        time.sleep(0.001)
""")


def test_sigkill_bag_readable_up_to_last_chunk(tmp_path):
    bag = tmp_path / "killed"
    code = KILLED_WRITER.format(test_dir=os.path.dirname(__file__), bag=str(bag))
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    flushed = []
    try:
        deadline = time.monotonic() + 60
        while len(flushed) < 4 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if line.startswith("flushed"):
                flushed.append(int(line.split()[1]))
        # kill in the middle of the next chunk
        time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    assert len(flushed) == 4
    mcap = bag / "killed_0.mcap"
    assert not is_finalised(mcap) and not (bag / "metadata.yaml").exists()
    assert needs_repair(bag)
    # the mcap stream reader gets every complete chunk of the unfinished file (what analysis falls back
    # to); mcap_ros2's reader needs the summary and reads it only after the repair below
    from mcap.exceptions import McapError
    from mcap.records import Message
    from mcap.stream_reader import StreamReader
    from mcap_ros2.reader import read_ros2_messages

    n_stream = 0
    try:
        with open(mcap, "rb") as fh:
            for rec in StreamReader(fh).records:
                n_stream += isinstance(rec, Message)
    except (McapError, EOFError, ValueError):
        pass
    assert n_stream >= flushed[-1]
    rep = repair_bag(bag)
    assert rep.repaired and rep.messages >= flushed[-1]
    vals = [m.angular_velocity.z for _, _, m in read_messages(bag)]
    assert len(vals) >= flushed[-1]
    assert vals[: flushed[-1]] == [float(i) for i in range(flushed[-1])]  # nothing lost before the last chunk
    assert (bag / "killed_0.mcap.orig").exists() and is_finalised(mcap)
    n_mcap = sum(1 for _ in read_ros2_messages(str(mcap)))
    assert n_mcap == len(vals)
    assert not repair_bag(bag).repaired  # idempotent
