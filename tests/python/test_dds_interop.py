"""Interop with an independent DDS implementation: Eclipse Cyclone DDS (what rclpy uses under
rmw_cyclonedds) receives the suite's live messages, and drives policy_node with its own
state and preview samples, including bad ones."""

import math
import os
import subprocess
import tempfile
import time

import pytest
from cyclonedds.core import Qos, Policy
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from conftest import RLSHAP, ROOT, TARGET
from cyclone_discovery import Discovery
from ros_types import (AccelerationCommand, Explanation, SpeedLimitPreview, String,
                       TruncatedVehicleState, VehicleState)

QOS = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepLast(1000),
          Policy.Durability.Volatile)

CYCLONE_LOCALHOST = """<CycloneDDS><Domain id="any"><General>
<Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>
<AllowMulticast>false</AllowMulticast></General>
<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>40</MaxAutoParticipantIndex>
<Peers><Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>"""


@pytest.fixture(scope="module", autouse=True)
def cyclone_localhost():
    os.environ["CYCLONEDDS_URI"] = CYCLONE_LOCALHOST
    yield


def env(domain):
    e = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DISTRO="jazzy",
             RUST_LOG="info,rustdds=error,ros2_client=error")
    return e


def take_until(reader, pred, timeout):
    got = []
    end = time.time() + timeout
    while time.time() < end and not pred(got):
        got.extend(s for s in reader.take(N=1000) if s is not None)
        time.sleep(0.02)
    return got


def test_cyclone_receives_live_state_and_explanations():
    domain = 71
    dp = DomainParticipant(domain)
    states = DataReader(dp, Topic(dp, "rt/longicontrol/vehicle_state", VehicleState, qos=QOS), qos=QOS)
    expl = DataReader(dp, Topic(dp, "rt/longicontrol/explanation", Explanation, qos=QOS), qos=QOS)
    # Cyclone's discovery: every endpoint of the running demo, readers and writers.
    discovery = Discovery(domain)
    with tempfile.TemporaryDirectory() as d:
        bg = os.path.join(d, "bg.csv")
        subprocess.run([RLSHAP, "rollout", "--preset", "paper", "--constant", "0.6", "--out", bg], check=True,
                       capture_output=True)
        log = open(os.path.join(d, "launch.log"), "w")
        launch = subprocess.Popen([RLSHAP, "launch", str(ROOT / "launch_configs/demo.launch.yaml"),
                                   f"background:={bg}", "subscribers:=5", "method:=deep"],
                                  env=env(domain), stdout=log, stderr=subprocess.STDOUT)
        try:
            got_states = take_until(states, lambda g: any(s.terminated for s in g), 90)
            endpoints = [e for e in discovery.poll() if not e[1].startswith("DCPS")]
            got_expl = take_until(expl, lambda g: len(g) >= len(got_states) - 1, 60)
            assert launch.wait(timeout=60) == 0, open(os.path.join(d, "launch.log")).read()
        finally:
            launch.kill()
            discovery.close()
    assert got_states and got_states[-1].terminated
    steps = [s.step for s in got_states]
    assert steps == list(range(len(steps))), "every state once, in order"
    for s in got_states:
        assert s.header.frame_id == "route"
        assert s.header.stamp.sec * 10**9 + s.header.stamp.nanosec == s.step * 100_000_000
        assert 0.0 <= s.velocity < 40.0 and 0.0 <= s.position <= 1001.0
        assert math.isfinite(s.reward) and s.energy_factor == 1.0
        assert s.speeding == (s.velocity > 0 and s.reward_safe == -1.0) or s.step == 0
    last = got_states[-1]
    assert last.position >= 1000.0 and not last.truncated
    types = {}
    for kind, topic, ty, _ in endpoints:
        types.setdefault(topic, set()).add(ty)
    assert len(types) >= 8, types
    assert {t: tys for t, tys in types.items() if len(tys) != 1} == {}, "one type per topic"
    assert types["rt/clock"] == {"rosgraph_msgs::msg::dds_::Clock_"}
    clock = {kind for kind, topic, _, _ in endpoints if topic == "rt/clock"}
    assert clock == {"writer", "reader"}, "sim_node writes /clock, every node's spinner reads it"
    for topic in ("vehicle_state", "speed_limit_preview", "acceleration_command", "explanation"):
        assert len(types[f"rt/longicontrol/{topic}"]) == 1
    assert len(got_expl) == len(got_states) - 1
    for e in got_expl:
        # the shipped actor takes the paper's 7 features
        assert e.method == "deep" and len(e.feature_names) == 7
        assert e.feature_names[0] == "velocity" and e.feature_names[-1] == "future_distance_2"
        assert len(e.shap_values) == len(e.feature_values) == len(e.feature_values_normalized) == 7
        assert abs(e.base_value + sum(e.shap_values) - e.model_output) < 1e-5
        assert abs(e.additivity_residual) < 1e-5 and e.background_size > 0
        s = got_states[e.step]
        assert e.header.stamp == s.header.stamp
        assert e.feature_values[0] == s.velocity and e.feature_values[1] == s.prev_acceleration


def preview(step, limit=50 / 3.6):
    return SpeedLimitPreview(episode=0, step=step, current_limit=limit, future_limit_1=limit, future_limit_2=limit,
                             future_distance_1=150.0, future_distance_2=150.0, horizon=150.0)


def test_cyclone_publisher_drives_policy_node_and_bad_input_is_survived():
    domain = 72
    dp = DomainParticipant(domain)
    w_state = DataWriter(dp, Topic(dp, "rt/longicontrol/vehicle_state", VehicleState, qos=QOS), qos=QOS)
    w_prev = DataWriter(dp, Topic(dp, "rt/longicontrol/speed_limit_preview", SpeedLimitPreview, qos=QOS), qos=QOS)
    cmds = DataReader(dp, Topic(dp, "rt/longicontrol/acceleration_command", AccelerationCommand, qos=QOS), qos=QOS)
    # A second participant publishes wrong things: a truncated payload under the state's type
    # name, and a foreign type on the state topic (which DDS must not match).
    dp2 = DomainParticipant(domain)
    w_trunc = DataWriter(dp2, Topic(dp2, "rt/longicontrol/vehicle_state", TruncatedVehicleState, qos=QOS), qos=QOS)
    dp3 = DomainParticipant(domain)
    w_wrong = DataWriter(dp3, Topic(dp3, "rt/longicontrol/vehicle_state", String, qos=QOS), qos=QOS)
    paper_actor = str(ROOT / "models/paper_ddpg_actor.safetensors")
    policy = subprocess.Popen([str(TARGET / "policy_node"), "--model", paper_actor], env=env(domain), stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.time() + 30
        while time.time() < deadline and not (w_state.get_matched_subscriptions() and cmds.get_matched_publications()):
            time.sleep(0.05)
        time.sleep(0.5)
        w_state.write(VehicleState(step=0, velocity=0.0, energy_factor=1.0))
        w_prev.write(preview(0))
        first = take_until(cmds, lambda g: len(g) >= 1, 20)
        assert len(first) == 1 and first[0].step == 0
        assert abs(first[0].action - 1.0) < 1e-3 and not first[0].fallback  # full throttle at the start

        w_wrong.write(String(data="not a vehicle state"))
        w_trunc.write(TruncatedVehicleState(step=1))
        w_prev.write(preview(1))
        w_state.write(VehicleState(step=2, velocity=float("nan"), energy_factor=1.0))
        w_prev.write(preview(2))
        w_state.write(VehicleState(step=3, velocity=12.0, prev_acceleration=0.2, energy_factor=1.0))
        w_prev.write(preview(3))
        more = take_until(cmds, lambda g: any(c.step == 3 for c in g), 20)
        by_step = {c.step: c for c in more}
        assert 1 not in by_step, "the truncated state must not produce a command"
        assert by_step[2].fallback and by_step[2].action == 0.0, "NaN input gets the fallback"
        assert not by_step[3].fallback and -1.0 <= by_step[3].action <= 1.0
        assert all(math.isfinite(c.action) for c in more)
        assert policy.poll() is None, "policy_node must survive bad input"
    finally:
        policy.terminate()
        out, _ = policy.communicate(timeout=20)
    assert "panicked" not in out
    assert "undecodable" in out or "dropping" in out, out[-2000:]


def test_sim_node_ignores_commands_for_unknown_steps():
    domain = 73
    dp = DomainParticipant(domain)
    states = DataReader(dp, Topic(dp, "rt/longicontrol/vehicle_state", VehicleState, qos=QOS), qos=QOS)
    prev = DataReader(dp, Topic(dp, "rt/longicontrol/speed_limit_preview", SpeedLimitPreview, qos=QOS), qos=QOS)
    w_cmd = DataWriter(dp, Topic(dp, "rt/longicontrol/acceleration_command", AccelerationCommand, qos=QOS), qos=QOS)
    sim = subprocess.Popen([str(TARGET / "sim_node"), "--preset", "paper", "--resend-ms", "100000"], env=env(domain),
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        first = take_until(states, lambda g: len(g) >= 1, 30)
        assert [s.step for s in first] == [0]
        w_cmd.write(AccelerationCommand(episode=0, step=999, action=1.0))
        w_cmd.write(AccelerationCommand(episode=7, step=0, action=1.0))
        w_cmd.write(AccelerationCommand(episode=0, step=0, action=float("nan")))
        assert take_until(states, lambda g: len(g) >= 1, 1.5) == [], "no step on a wrong or invalid command"
        w_cmd.write(AccelerationCommand(episode=0, step=0, action=1.0))
        nxt = take_until(states, lambda g: len(g) >= 1, 10)
        assert [s.step for s in nxt] == [1] and nxt[0].velocity > 0
        assert sim.poll() is None
    finally:
        sim.terminate()
        out, _ = sim.communicate(timeout=20)
    assert "panicked" not in out
    assert "commands ignored 2, invalid 1" in out, out[-1500:]
