"""The suite across machines with another vendor on the wire: sim_node and policy_node in one
network namespace, explainer_node and recorder_node in a second, a Cyclone DDS participant
(the Python binding, what rclpy uses under rmw_cyclonedds) in a third, all on one bridge with
multicast (addresses from 198.18.0.0/15). Cyclone receives every state, preview, command and
explanation once, in order. Skipped, saying so, where namespaces cannot be created."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import ROOT, TARGET

PREFIX = f"rlhpy{os.getpid() % 100000}"
NET = 60 + os.getpid() % 100


def sh(*cmd):
    subprocess.run(cmd, check=True, capture_output=True)


@pytest.fixture
def hosts():
    bridge = PREFIX + "br"
    r = subprocess.run(["ip", "netns", "add", bridge], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot create network namespaces ({r.stderr.strip()}); run as root")
    names = []
    try:
        sh("ip", "-n", bridge, "link", "add", "rlhbr", "type", "bridge", "mcast_snooping", "0")
        sh("ip", "-n", bridge, "link", "set", "rlhbr", "up")
        for i in range(3):
            ns = f"{PREFIX}{'abc'[i]}"
            sh("ip", "netns", "add", ns)
            names.append(ns)
            sh("ip", "link", "add", f"rlh{i}h", "netns", ns, "type", "veth", "peer", "name", f"rlh{i}p", "netns", bridge)
            sh("ip", "-n", bridge, "link", "set", f"rlh{i}p", "master", "rlhbr", "up")
            sh("ip", "-n", ns, "link", "set", "lo", "up")
            sh("ip", "-n", ns, "addr", "add", f"198.18.{NET}.{i + 1}/24", "dev", f"rlh{i}h")
            sh("ip", "-n", ns, "link", "set", f"rlh{i}h", "up")
            sh("ip", "-n", ns, "route", "add", "224.0.0.0/4", "dev", f"rlh{i}h")
        yield names
    finally:
        for ns in names + [bridge]:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def start(ns, args, log, domain):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_DISTRO="jazzy",
               RUST_LOG="info,rustdds=error,ros2_client=error")
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
    env.pop("CYCLONEDDS_URI", None)
    return subprocess.Popen(["ip", "netns", "exec", ns] + args, env=env, stdout=log, stderr=subprocess.STDOUT)


def test_cyclone_on_a_third_host_receives_everything(hosts, tmp_path):
    domain = 96
    a, b, c = hosts
    logs = {n: open(tmp_path / f"{n}.log", "w") for n in ["cyclone", "recorder", "explainer", "policy", "sim"]}
    out = tmp_path / "cyclone.json"
    procs = {}
    try:
        procs["cyclone"] = start(c, [sys.executable, str(Path(__file__).parent / "cyclone_listen.py"), str(domain),
                                     "120", str(out)], logs["cyclone"], domain)
        procs["recorder"] = start(b, [str(TARGET / "recorder_node"), "--output", str(tmp_path / "bag")],
                                  logs["recorder"], domain)
        procs["explainer"] = start(b, [str(TARGET / "explainer_node"), "--method", "deep"], logs["explainer"], domain)
        procs["policy"] = start(a, [str(TARGET / "policy_node")], logs["policy"], domain)
        time.sleep(1.0)
        # Cyclone is the fourth state subscriber sim_node waits for.
        procs["sim"] = start(a, [str(TARGET / "sim_node"), "--preset", "paper", "--wait-subscribers", "4",
                                 "--linger-ms", "2000"], logs["sim"], domain)
        assert procs["sim"].wait(timeout=180) == 0
        assert procs["cyclone"].wait(timeout=150) == 0
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(2)
        for p in procs.values():
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
    text = {n: (tmp_path / f"{n}.log").read_text() for n in logs}
    got = json.loads(out.read_text())
    n = got["terminal"]
    assert n is not None and n > 700, text
    steps = got["steps"]
    assert steps["vehicle_state"] == list(range(n + 1)), "every state once, in order"
    assert steps["speed_limit_preview"] == list(range(n + 1))
    assert steps["acceleration_command"] == list(range(n))
    assert steps["explanation"] == list(range(n)), text["explainer"][-2000:]
    assert "panicked" not in "".join(text.values())
