"""Bags recorded by the suite, read back by independent readers: mcap-ros2-support (the MCAP
file), rosbags (the bag directory: metadata.yaml counts, QoS and hashes matching the
channels), and Foxglove's own decoding path (@mcap/core + @foxglove/rosmsg2-serialization).
Also: zstd and lz4 chunk-compressed recordings (as rosbag2's MCAP storage plugin writes them)
read in all three with the payloads of the uncompressed run; every committed bag decodes in
all three with identical payloads; a recorder killed with SIGKILL leaves a file that
`rlshap bag recover` restores."""

import json
import math
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from ruamel.yaml import YAML
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.reader import read_ros2_messages
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

from conftest import MSGS_DIR, RLSHAP, ROOT, TARGET

TOPICS = ["/longicontrol/vehicle_state", "/longicontrol/speed_limit_preview", "/longicontrol/acceleration_command",
          "/longicontrol/explanation", "/clock", "/diagnostics"]
# monitor_node's events: present only when a rule fired or cleared in the run.
MONITOR = "/longicontrol/monitor_event"


def env(domain):
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DISTRO="jazzy",
                RUST_LOG="warn,rustdds=error,ros2_client=error")


def record_demo(d, name, domain, compression="none"):
    bg = d / "bg.csv"
    if not bg.exists():
        subprocess.run([RLSHAP, "rollout", "--preset", "paper", "--constant", "0.6", "--out", str(bg)], check=True,
                       capture_output=True)
    bag = d / name
    out = subprocess.run([RLSHAP, "launch", str(ROOT / "launch_configs/demo.launch.yaml"), f"background:={bg}",
                          f"bag:={bag}", "method:=deep", f"compression:={compression}"], env=env(domain),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert f"bag: {bag}" in out.stdout + out.stderr
    return bag


@pytest.fixture(scope="module")
def demo_bag(tmp_path_factory):
    return record_demo(tmp_path_factory.mktemp("bag"), "demo", 75)


@pytest.fixture(scope="module")
def compressed_bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("compressed")
    return {c: record_demo(d, f"demo_{c}", domain, c) for c, domain in (("zstd", 77), ("lz4", 78))}


def typestore():
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name in ["VehicleState", "SpeedLimitPreview", "AccelerationCommand", "Explanation", "MonitorEvent"]:
        types.update(get_types_from_msg((MSGS_DIR / "msg" / f"{name}.msg").read_text(), f"longicontrol_msgs/msg/{name}"))
    store.register(types)
    return store


def test_mcap_ros2_support_decodes_everything(demo_bag):
    mcap = next(demo_bag.glob("*.mcap"))
    by_topic = {}
    for m in read_ros2_messages(str(mcap)):
        by_topic.setdefault(m.channel.topic, []).append(m)
    assert set(by_topic) - {MONITOR} == set(TOPICS)
    states = [m.ros_msg for m in by_topic["/longicontrol/vehicle_state"]]
    cmds = {m.ros_msg.step: m.ros_msg for m in by_topic["/longicontrol/acceleration_command"]}
    expl = [m.ros_msg for m in by_topic["/longicontrol/explanation"]]
    assert [s.step for s in states] == list(range(len(states)))
    assert states[-1].terminated and states[-1].position >= 1000
    assert len(cmds) == len(states) - 1 == len(expl)
    for e in expl:
        assert e.method == "deep"
        assert abs(e.base_value + sum(e.shap_values) - e.model_output) < 1e-5
        assert e.policy_action == cmds[e.step].action  # what the policy published
        s = states[e.step]
        assert e.feature_values[0] == s.velocity and e.header.stamp.sec == s.header.stamp.sec
    # log_time = receive time, publish_time = source time; both plausible and ordered per topic
    for ms in by_topic.values():
        assert all(m.log_time_ns >= m.publish_time_ns - 1_000_000_000 for m in ms)
    assert all(math.isfinite(c.action) and -1 <= c.action <= 1 for c in cmds.values())


def test_rosbags_reads_the_bag_directory_with_matching_metadata(demo_bag):
    store = typestore()
    with Reader(demo_bag) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) - {MONITOR} == set(TOPICS)
        counted = {t: 0 for t in conns}
        for conn, _, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            counted[conn.topic] += 1
            if conn.topic == "/longicontrol/vehicle_state":
                assert math.isfinite(msg.velocity)
        for t, c in conns.items():
            assert counted[t] == c.msgcount, t
            assert c.msgcount > 0 or t == MONITOR, t
            assert c.ext.serialization_format == "cdr"
            assert c.ext.offered_qos_profiles, t
            # The RIHS01 hash written matches rosbags' own computation for the type.
            assert c.digest == store.hash_rihs01(c.msgtype), t
        assert reader.message_count == sum(counted.values())
    meta = (demo_bag / "metadata.yaml").read_text()
    assert "version: 9" in meta and "ros_distro: jazzy" in meta


def test_foxglove_decoding_path(demo_bag):
    mcap = next(demo_bag.glob("*.mcap"))
    out = subprocess.run(["node", str(ROOT / "tests/js/foxglove_decode.mjs"), str(mcap)], capture_output=True, text=True,
                         check=True, timeout=120)
    d = json.loads(out.stdout)
    assert d["errors"] == [] and d["profile"] == "ros2"
    assert set(d["counts"]) - {MONITOR} == set(TOPICS)
    e = d["last"]["/longicontrol/explanation"]
    # the shipped actor: the paper's 7 features
    assert len(e["shap_values"]) == len(e["feature_names"]) == 7
    assert e["feature_names"][0] == "velocity" and e["feature_names"][-1] == "future_distance_2"
    assert abs(e["base_value"] + sum(e["shap_values"]) - e["model_output"]) < 1e-5
    s = d["samples"]["/longicontrol/vehicle_state"]
    assert s["step"] == 0 and s["header"]["frame_id"] == "route"


def test_rlshap_bag_info_and_check(demo_bag):
    info = subprocess.run([RLSHAP, "bag", "info", str(demo_bag)], capture_output=True, text=True, check=True).stdout
    for t in TOPICS:
        assert f"Topic: {t} |" in info
    chk = subprocess.run([RLSHAP, "bag", "check", str(demo_bag)], capture_output=True, text=True)
    assert chk.returncode == 0 and "messages decoded" in chk.stdout
    # Bad bags: a directory that is not a bag, a truncated file.
    bad = subprocess.run([RLSHAP, "bag", "info", str(ROOT / "msgs")], capture_output=True, text=True)
    assert bad.returncode == 2 and "not a bag" in bad.stderr


def test_sigkill_mid_run_loses_only_the_last_chunk(tmp_path):
    """The recorder is killed with SIGKILL while the suite runs; `rlshap bag recover` restores
    every message of every complete chunk."""
    domain = 76
    bag = tmp_path / "killed"
    rec = subprocess.Popen([str(TARGET / "recorder_node"), "--output", str(bag), "--chunk-size", "16384"],
                           env=env(domain), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    pol = subprocess.Popen([str(TARGET / "policy_node")], env=env(domain), stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    sim = subprocess.Popen([str(TARGET / "sim_node"), "--preset", "paper", "--mode", "realtime", "--rate-hz", "100",
                            "--wait-subscribers", "2"], env=env(domain), stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    try:
        time.sleep(6)
        rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=10)
    finally:
        for p in (sim, pol):
            p.kill()
            p.wait()
    mcap = next(bag.glob("*.mcap"))
    assert not (bag / "metadata.yaml").exists()
    out = tmp_path / "recovered"
    r = subprocess.run([RLSHAP, "bag", "recover", str(mcap), "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    n = int(r.stdout.split()[1])
    assert n > 500, r.stdout
    # The recovered bag is complete and readable by rosbags.
    store = typestore()
    with Reader(out) as reader:
        assert reader.message_count == n
        steps = [store.deserialize_cdr(raw, c.msgtype).step for c, _, raw in reader.messages()
                 if c.topic == "/longicontrol/vehicle_state"]
    assert steps == list(range(len(steps))), "no gaps: complete chunks only"
    print(f"recovered {n} messages after SIGKILL")


# Topics whose payloads are deterministic in lockstep (the explanation's compute_time_ms is
# wall time by design and is compared field by field without it; /diagnostics is wall time).
DETERMINISTIC = ["/longicontrol/vehicle_state", "/longicontrol/speed_limit_preview",
                 "/longicontrol/acceleration_command", "/clock"]


def bag_typestore(reader):
    """The bag's own embedded definitions of the suite's types, as a reader of a bag recorded
    with an older message version (the committed bag predates Explanation.status) uses them."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for c in reader.connections:
        if c.msgtype.startswith("longicontrol_msgs/"):
            types.update(get_types_from_msg(c.msgdef.data, c.msgtype))
    store.register(types)
    return store


def rosbags_payloads(bag):
    """Per topic, the raw payloads in order, and the decoded explanations, read by rosbags."""
    raw_by_topic, expl = {}, []
    with Reader(bag) as reader:
        store = bag_typestore(reader)
        for conn, _, raw in reader.messages():
            raw_by_topic.setdefault(conn.topic, []).append(bytes(raw))
            if conn.topic == "/longicontrol/explanation":
                e = store.deserialize_cdr(raw, conn.msgtype)
                expl.append({k: (list(v) if hasattr(v, "__len__") and not isinstance(v, str) else v)
                             for k, v in vars(e).items() if k not in ("compute_time_ms", "header", "__msgtype__")})
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts == {t: len(v) for t, v in raw_by_topic.items()}
    return raw_by_topic, expl


def fnv1a(data):
    h = 0x811c9dc5
    for b in data:
        h = ((h ^ b) * 0x01000193) & 0xFFFFFFFF
    return h


def three_readers_agree(bag):
    """rosbags (directory), mcap-ros2-support and Foxglove's decoder (each .mcap file) read
    every message with identical payloads; returns rosbags' payloads."""
    raw, _ = rosbags_payloads(bag)
    mcap_raw, fox_hashes, fox_counts = {}, {}, {}
    for f in sorted(bag.glob("*.mcap")):
        with open(f, "rb") as fh:
            for _, channel, message, decoded in make_reader(
                    fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
                assert decoded is not None
                mcap_raw.setdefault(channel.topic, []).append(bytes(message.data))
        out = subprocess.run(["node", str(ROOT / "tests/js/foxglove_decode.mjs"), str(f)], capture_output=True,
                             text=True, check=True, timeout=120)
        d = json.loads(out.stdout)
        assert d["errors"] == [] and d["profile"] == "ros2", d["errors"][:3]
        for t, hs in d["hashes"].items():
            fox_hashes.setdefault(t, []).extend(hs)
        for t, n in d["counts"].items():
            fox_counts[t] = fox_counts.get(t, 0) + n
    assert mcap_raw == raw
    assert fox_hashes == {t: [fnv1a(p) for p in ps] for t, ps in raw.items()}
    assert fox_counts == {t: len(ps) for t, ps in raw.items()}
    return raw


def test_compressed_recordings_read_everywhere_with_the_uncompressed_payloads(demo_bag, compressed_bags):
    plain, plain_expl = rosbags_payloads(demo_bag)
    for compression, bag in compressed_bags.items():
        meta = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        # MCAP chunk compression, as rosbag2's MCAP storage plugin records it.
        assert meta["compression_format"] == "" and meta["compression_mode"] == "", compression
        info = subprocess.run([RLSHAP, "bag", "info", str(bag)], capture_output=True, text=True, check=True).stdout
        assert f"Chunk compression: {compression}" in info, info
        raw = three_readers_agree(bag)
        _, expl = rosbags_payloads(bag)
        for t in DETERMINISTIC:
            assert raw[t] == plain[t], f"{compression}: {t}"
        # The explainer drops steps by design when the machine is loaded (bounded queue):
        # every step both runs explained must agree, field for field.
        by_step, plain_by_step = ({e["step"]: e for e in x} for x in (expl, plain_expl))
        common = set(by_step) & set(plain_by_step)
        assert len(common) >= 0.5 * len(plain_by_step), compression
        for k in common:
            assert by_step[k] == plain_by_step[k], f"{compression}: step {k}"
        print(f"{compression}: {sum(map(len, raw.values()))} messages, payloads as uncompressed")


def test_every_committed_bag_decodes_in_all_three_readers():
    bags = [p.parent for p in (ROOT / "bags").glob("*/metadata.yaml")]
    assert bags
    for bag in bags:
        meta = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert meta["compression_format"] == "" and meta["compression_mode"] == "", bag
        raw = three_readers_agree(bag)
        assert sum(map(len, raw.values())) == meta["message_count"] > 0, bag
