"""Both launch files run under ROS 2 Jazzy's own launch library (ros2/launch from source, see
jazzy_launch.py), as `ros2 launch` runs them, and the demo's bag equals the one `rlshap launch`
writes: 750 states and previews, 749 commands and explanations, payload for payload (the
explanation's wall-time compute_time_ms aside). `ros2 launch` stops every node at once when
sim_node exits; nothing may be lost.

Runs when RLSHAP_ROS2_LAUNCH points to a checkout of ros2/launch (branch jazzy); skipped
otherwise (CI cannot fetch it; the command lines Jazzy's launch gives are checked there from
committed data: nodes/launch/tests/corpus)."""

import os
import sys
import subprocess

import pytest
from mcap_ros2.reader import read_ros2_messages
from mcap.reader import make_reader

import jazzy_launch
from conftest import RLSHAP, ROOT, TARGET

SRC = jazzy_launch.checkout()
pytestmark = pytest.mark.skipif(SRC is None, reason=f"Jazzy's launch library not available: {jazzy_launch.HOW_TO_GET}")

DETERMINISTIC = ["/longicontrol/vehicle_state", "/longicontrol/speed_limit_preview",
                 "/longicontrol/acceleration_command", "/clock"]


def env(domain, tmp):
    e = dict(os.environ, ROS_DOMAIN_ID=str(domain), RLSHAP_LOOPBACK="1", ROS_DISTRO="jazzy",
             RUST_LOG="warn,rustdds=error,ros2_client=error", ROS_LOG_DIR=str(tmp / "ros_log"),
             PATH=f"{TARGET}{os.pathsep}{os.environ['PATH']}")
    e.update(jazzy_launch.environment(SRC, tmp / "jazzy_env"))
    return e


def jazzy(file, args, domain, tmp):
    out = subprocess.run([sys.executable, str(ROOT / "tests/python/jazzy_launch.py"),
                          "run", str(ROOT / file), *args], env=env(domain, tmp), cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert "was required: shutting down launched system" in out.stdout + out.stderr
    return out


def messages(bag):
    mcap = next(bag.glob("*.mcap"))
    by_topic = {}
    with open(mcap, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            by_topic.setdefault(channel.topic, []).append(message.data)
    decoded = {}
    for m in read_ros2_messages(str(mcap), topics=["/longicontrol/explanation"]):
        decoded.setdefault(m.channel.topic, []).append(m.ros_msg)
    return by_topic, decoded.get("/longicontrol/explanation", [])


def plain(x):
    """A decoded message as nested dicts and lists."""
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    fields = getattr(x, "__slots__", None) or list(getattr(x, "__dict__", {}))
    if fields and not isinstance(x, (str, bytes, int, float)):
        return {k: plain(getattr(x, k)) for k in fields}
    return x


def counts(by_topic):
    return {t: len(v) for t, v in by_topic.items()}


def test_demo_under_jazzy_launch_records_everything_and_matches_rlshap_launch(tmp_path):
    bag_j = tmp_path / "bag_jazzy"
    jazzy("launch_configs/demo.launch.yaml", [f"bag:={bag_j}"], 86, tmp_path)
    bag_r = tmp_path / "bag_rlshap"
    out = subprocess.run([RLSHAP, "launch", str(ROOT / "launch_configs/demo.launch.yaml"), f"bag:={bag_r}"],
                         env=env(87, tmp_path), cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    raw_j, expl_j = messages(bag_j)
    raw_r, expl_r = messages(bag_r)
    c = counts(raw_j)
    print("Jazzy's launch:", c, "rlshap launch:", counts(raw_r))
    assert (c["/longicontrol/vehicle_state"], c["/longicontrol/speed_limit_preview"],
            c["/longicontrol/acceleration_command"], c["/longicontrol/explanation"]) == (750, 750, 749, 749)
    for t in DETERMINISTIC:
        assert raw_j[t] == raw_r[t], t
    assert [e.step for e in expl_j] == list(range(749))
    strip = lambda e: {k: v for k, v in plain(e).items() if k != "compute_time_ms"}
    assert "shap_values" in strip(expl_j[0])
    assert [strip(e) for e in expl_j] == [strip(e) for e in expl_r]


def test_paper_launch_runs_under_jazzy_launch(tmp_path):
    bag = tmp_path / "paper"
    jazzy("launch_configs/paper.launch.yaml", [f"bag:={bag}"], 88, tmp_path)
    raw, expl = messages(bag)
    c = counts(raw)
    print("Jazzy's launch, paper:", c)
    states = c["/longicontrol/vehicle_state"]
    assert states > 100
    assert c["/longicontrol/speed_limit_preview"] == states
    assert c["/longicontrol/acceleration_command"] == c["/longicontrol/explanation"] == states - 1
    assert {e.method for e in expl} == {"deep"}
