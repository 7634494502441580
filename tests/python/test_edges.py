"""Nodes at the edges, driven from another DDS vendor (Eclipse Cyclone DDS): physically
impossible, extreme and out-of-order states and previews into policy_node and explainer_node.
Every command must be finite and in [-1, 1]; each impossible state gets the fallback and a
diagnostics ERROR naming the feature and its value; a plausible state outside the training
range gets a normal command, a diagnostics WARN and (explainer) an explanation whose status
says so; policy_node never exits."""

import math
import os
import re
import subprocess
import time

import pytest
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from conftest import TARGET
from ros_types import (AccelerationCommand, DiagnosticArray, Explanation, Log, SpeedLimitPreview,
                       VehicleState)
from test_dds_interop import CYCLONE_LOCALHOST, QOS, env, take_until

OK, WARN, ERROR = 0, 1, 2
STATUS_OK, STATUS_OUTSIDE_TRAINING_RANGE = 0, 1
LIMIT = 50 / 3.6


@pytest.fixture(scope="module", autouse=True)
def cyclone_localhost():
    os.environ["CYCLONEDDS_URI"] = CYCLONE_LOCALHOST
    yield


def state(episode, step, **kw):
    kw.setdefault("velocity", 10.0)
    kw.setdefault("energy_factor", 1.0)
    return VehicleState(episode=episode, step=step, **kw)


def preview(episode, step, **kw):
    for k in ("current_limit", "future_limit_1", "future_limit_2"):
        kw.setdefault(k, LIMIT)
    kw.setdefault("future_distance_1", 150.0)
    kw.setdefault("future_distance_2", 150.0)
    kw.setdefault("horizon", 150.0)
    return SpeedLimitPreview(episode=episode, step=step, **kw)


# (name, state fields, preview fields, expected): "ok" a normal command, "warn" a normal command
# outside the training range, ("fallback", feature, value) refused naming feature = value.
CASES = [
    ("ordinary", {}, {}, "ok"),
    ("the issue's state", dict(velocity=-1e308, prev_acceleration=1e308),
     dict(current_limit=-5.0, future_limit_1=1e300, future_distance_1=-150.0), ("fallback", "velocity", -1e308)),
    ("velocity -1e308", dict(velocity=-1e308), {}, ("fallback", "velocity", -1e308)),
    ("velocity 1e308", dict(velocity=1e308), {}, ("fallback", "velocity", 1e308)),
    ("velocity -1", dict(velocity=-1.0), {}, ("fallback", "velocity", -1.0)),
    ("prev_acceleration 1e308", dict(prev_acceleration=1e308), {}, ("fallback", "prev_acceleration", 1e308)),
    ("prev_acceleration -1e308", dict(prev_acceleration=-1e308), {}, ("fallback", "prev_acceleration", -1e308)),
    ("current limit -5", {}, dict(current_limit=-5.0), ("fallback", "current_speed_limit", -5.0)),
    ("current limit 0", {}, dict(current_limit=0.0), ("fallback", "current_speed_limit", 0.0)),
    ("next limit 1e300", {}, dict(future_limit_1=1e300), ("fallback", "future_speed_limit_1", 1e300)),
    ("distance -150", {}, dict(future_distance_1=-150.0), ("fallback", "future_distance_1", -150.0)),
    ("distance beyond the horizon", {}, dict(future_distance_2=151.0), ("fallback", "future_distance_2", 151.0)),
    ("horizon -150", {}, dict(horizon=-150.0), ("fallback", "horizon", -150.0)),
    ("velocity NaN", dict(velocity=float("nan")), {}, ("fallback", "velocity", float("nan"))),
    ("limit inf", {}, dict(future_limit_2=float("inf")), ("fallback", "future_speed_limit_2", float("inf"))),
    ("negative zero", dict(velocity=-0.0, prev_acceleration=-0.0), dict(future_distance_1=-0.0), "ok"),
    ("subnormals", dict(velocity=5e-324, prev_acceleration=-5e-324), dict(future_distance_1=5e-324), "ok"),
    ("subnormal limit", {}, dict(current_limit=5e-324), "ok"),
    ("outside the training range", dict(velocity=41.2), {}, "warn"),
]


def parse_value(text, name):
    m = re.search(re.escape(name) + r" = (\S+)", text)
    return float(m.group(1)) if m else None


def same(a, b):
    return (math.isnan(a) and math.isnan(b)) or a == b


def messages(diags):
    return [(d.status[0].level, d.status[0].message, {kv.key: kv.value for kv in d.status[0].values})
            for d in diags if d.status]


def note_for(notes, episode, step):
    """The diagnostics reports about this step (they start with "episode E step S")."""
    return [n for n in notes if n[1].startswith((f"episode {episode} step {step}:",
                                                 f"episode {episode} step {step} not explained"))]


def test_policy_node_refuses_impossible_states_and_never_exits():
    domain = 74
    dp = DomainParticipant(domain)
    w_state = DataWriter(dp, Topic(dp, "rt/longicontrol/vehicle_state", VehicleState, qos=QOS), qos=QOS)
    w_prev = DataWriter(dp, Topic(dp, "rt/longicontrol/speed_limit_preview", SpeedLimitPreview, qos=QOS), qos=QOS)
    cmds = DataReader(dp, Topic(dp, "rt/longicontrol/acceleration_command", AccelerationCommand, qos=QOS), qos=QOS)
    diags = DataReader(dp, Topic(dp, "rt/diagnostics", DiagnosticArray, qos=QOS), qos=QOS)
    rosout = DataReader(dp, Topic(dp, "rt/rosout", Log, qos=QOS), qos=QOS)
    policy = subprocess.Popen([str(TARGET / "policy_node")], env=env(domain), stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    got, notes = [], []
    try:
        deadline = time.time() + 30
        while time.time() < deadline and not (w_state.get_matched_subscriptions() and w_prev.get_matched_subscriptions()
                                              and cmds.get_matched_publications()):
            time.sleep(0.05)
        time.sleep(0.5)
        # Paced: the suite's readers keep the last 10 samples per topic.
        for step, (_, s, p, _) in enumerate(CASES):
            w_state.write(state(0, step, **s))
            w_prev.write(preview(0, step, **p))
            time.sleep(0.02)
        n = len(CASES)
        got += take_until(cmds, lambda g: len({c.step for c in g}) >= n, 20)
        # Mismatched episode/step: a state and a preview that do not belong together get no
        # command; its partner arriving later completes the step.
        w_state.write(state(0, n))
        w_prev.write(preview(0, n + 1))
        w_prev.write(preview(1, n))
        assert take_until(cmds, lambda g: False, 1.0) == [], "no command without a matching preview"
        w_prev.write(preview(0, n))
        # Out of order, duplicates, another episode: accepted (jumps are counted).
        for e, k in [(0, n + 5), (0, n + 2), (0, n + 2), (3, 0), (3, 0)]:
            w_state.write(state(e, k))
            w_prev.write(preview(e, k))
            time.sleep(0.05)
        later = take_until(cmds, lambda g: len(g) >= 6, 20)
        got += later
        time.sleep(1.5)  # the next periodic report carries the counters
        notes += messages(take_until(diags, lambda g: False, 0.5))
        logs = take_until(rosout, lambda g: False, 0.2)
        assert policy.poll() is None, "policy_node must never exit on bad input"
    finally:
        policy.terminate()
        out, _ = policy.communicate(timeout=20)
    assert "panicked" not in out

    for c in got:
        assert math.isfinite(c.action) and -1.0 <= c.action <= 1.0, c
    by_step = {}
    for c in got:
        by_step.setdefault((c.episode, c.step), []).append(c)
    for step, (name, _, _, want) in enumerate(CASES):
        cs = by_step.get((0, step))
        assert cs and len(cs) == 1, f"{name}: one command, got {cs}"
        c = cs[0]
        mine = note_for(notes, 0, step)
        if want in ("ok", "warn"):
            assert not c.fallback, name
            if want == "ok":
                assert not mine, f"{name}: no diagnostics note, got {mine}"
            else:
                assert [m[0] for m in mine] == [WARN], f"{name}: {mine}"
                assert "outside the training range: velocity = 41.2 m/s" in mine[0][1]
        else:
            _, feature, value = want
            assert c.fallback and c.action == 0.0, f"{name}: fallback expected, got {c}"
            assert [m[0] for m in mine] == [ERROR], f"{name}: one ERROR, got {mine}"
            assert same(parse_value(mine[0][1], feature), value), f"{name}: {mine[0][1]}"
    assert [len(by_step[(0, n)])] == [1], "the late-completed step is answered once"
    assert (0, n + 1) not in by_step and (1, n) not in by_step
    assert len(by_step[(0, n + 2)]) == 2, "a re-sent state is answered again"
    assert len(by_step[(3, 0)]) == 2 and (0, n + 5) in by_step
    # Jumps: n -> n+5 (far), n+5 -> n+2 (back), n+2 -> episode 3 step 0 (another episode).
    jumps = [m for m in notes if "jumped" in m[1]]
    assert jumps and all(m[0] == WARN for m in jumps), jumps
    last = notes[-1][2]
    n_bad = sum(1 for c in CASES if isinstance(c[3], tuple))
    assert int(last["implausible_inputs"]) == n_bad and int(last["fallbacks"]) == n_bad
    assert int(last["outside_training_range"]) == 1
    assert int(last["state_jumps"]) == 3, last
    # /rosout names the caller's file, function and line.
    refused = [entry for entry in logs if "implausible input: velocity = -1e308" in entry.msg]
    assert refused, [entry.msg for entry in logs][:5]
    assert all(entry.file == "nodes/policy/src/lib.rs" and entry.function == "rlshap_policy_node::run"
               and entry.line > 0 and entry.level == 40 for entry in refused), refused[0]
    # The log names the refused feature too.
    assert "implausible input: velocity = -1e308" in out, out[-3000:]


def test_explainer_node_explains_only_plausible_states_and_says_when_outside_training():
    domain = 76
    dp = DomainParticipant(domain)
    w_state = DataWriter(dp, Topic(dp, "rt/longicontrol/vehicle_state", VehicleState, qos=QOS), qos=QOS)
    w_prev = DataWriter(dp, Topic(dp, "rt/longicontrol/speed_limit_preview", SpeedLimitPreview, qos=QOS), qos=QOS)
    w_cmd = DataWriter(dp, Topic(dp, "rt/longicontrol/acceleration_command", AccelerationCommand, qos=QOS), qos=QOS)
    expl = DataReader(dp, Topic(dp, "rt/longicontrol/explanation", Explanation, qos=QOS), qos=QOS)
    diags = DataReader(dp, Topic(dp, "rt/diagnostics", DiagnosticArray, qos=QOS), qos=QOS)
    node = subprocess.Popen([str(TARGET / "explainer_node"), "--method", "amortized"], env=env(domain),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    got, notes = [], []
    cases = CASES + [("NaN command", {}, {}, ("fallback", "action", float("nan"))),
                     ("command out of range", {}, {}, ("fallback", "action", 7.0))]
    try:
        deadline = time.time() + 30
        while time.time() < deadline and not (w_cmd.get_matched_subscriptions() and expl.get_matched_publications()):
            time.sleep(0.05)
        time.sleep(0.5)

        def send(e, k, s=None, p=None, action=0.25):
            w_state.write(state(e, k, **(s or {})))
            w_prev.write(preview(e, k, **(p or {})))
            w_cmd.write(AccelerationCommand(episode=e, step=k, action=action))
            time.sleep(0.03)

        for step, (name, s, p, _) in enumerate(cases):
            action = {"NaN command": float("nan"), "command out of range": 7.0}.get(name, 0.25)
            send(0, step, s, p, action)
        n = len(cases)
        # Duplicates are explained once; a mismatched preview never completes its step.
        send(0, n)
        send(0, n)
        w_state.write(state(0, n + 1))
        w_prev.write(preview(0, n + 2))
        w_cmd.write(AccelerationCommand(episode=0, step=n + 1, action=0.1))
        # A restart (back to step 0) and another episode: accepted, explained, counted.
        send(0, 0)
        send(4, 0)
        want = sum(1 for c in cases if c[3] in ("ok", "warn")) + 3
        got += take_until(expl, lambda g: len(g) >= want, 60)
        time.sleep(1.5)
        notes += messages(take_until(diags, lambda g: False, 0.5))
        assert node.poll() is None
    finally:
        node.terminate()
        out, _ = node.communicate(timeout=60)
    assert "panicked" not in out

    by_step = {}
    for e in got:
        by_step.setdefault((e.episode, e.step), []).append(e)
        assert all(math.isfinite(x) for x in e.shap_values + e.feature_values + [e.base_value, e.model_output])
        assert abs(e.base_value + sum(e.shap_values) - e.model_output) < 1e-5
    for step, (name, _, _, want) in enumerate(cases):
        es = by_step.get((0, step), [])
        mine = note_for(notes, 0, step)
        if want == "ok":
            first = es[0] if es else None
            assert first and first.status == STATUS_OK and first.status_detail == "", f"{name}: {es}"
            assert not mine, f"{name}: {mine}"
        elif want == "warn":
            assert len(es) == 1 and es[0].status == STATUS_OUTSIDE_TRAINING_RANGE, name
            assert es[0].status_detail == "outside the training range: velocity = 41.2 m/s"
            assert [m[0] for m in mine] == [WARN], mine
        else:
            _, feature, value = want
            assert es == [], f"{name}: not explained, got {es}"
            assert [m[0] for m in mine] == [ERROR], f"{name}: {mine}"
            if feature == "action":
                assert "not in [-1, 1]" in mine[0][1]
            else:
                assert same(parse_value(mine[0][1], feature), value), f"{name}: {mine[0][1]}"
    assert len(by_step[(0, n)]) == 1, "a duplicate is explained once"
    assert (0, n + 1) not in by_step
    assert len(by_step[(0, 0)]) == 2, "the restart's step 0 is explained again"
    assert len(by_step[(4, 0)]) == 1
    last = notes[-1][2]
    assert int(last["state_jumps"]) == 2, last
    assert int(last["outside_training_range"]) == 1


def test_dds_problems_reach_the_log_and_diagnostics():
    """An incompatible QoS from a peer (a best-effort writer for a reliable reader) is a real
    problem: policy_node logs it at WARN and /diagnostics carries it."""
    domain = 77
    dp = DomainParticipant(domain)
    best_effort = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(10), Policy.Durability.Volatile)
    w_state = DataWriter(dp, Topic(dp, "rt/longicontrol/vehicle_state", VehicleState, qos=best_effort),
                         qos=best_effort)
    diags = DataReader(dp, Topic(dp, "rt/diagnostics", DiagnosticArray, qos=QOS), qos=QOS)
    quiet_env = {k: v for k, v in env(domain).items() if k != "RUST_LOG"}  # the nodes' default levels
    policy = subprocess.Popen([str(TARGET / "policy_node")], env=quiet_env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        got = take_until(diags, lambda g: any(m[2].get("dds_problems") for m in messages(g)), 20)
        w_state.write(state(0, 0))
        assert policy.poll() is None
    finally:
        policy.terminate()
        out, _ = policy.communicate(timeout=20)
    noted = [m for m in messages(got) if m[2].get("dds_problems")]
    assert noted, "a diagnostics report counts the DDS problem"
    assert noted[0][0] == WARN and "QoS mismatch" in noted[0][1] + noted[0][2].get("dds_latest", ""), noted[0]
    assert re.search(r"WARN .*QoS mismatch", out), out[-2000:]
