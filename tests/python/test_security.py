"""DDS Security (SROS2) end to end, with the binaries built with `--features security`:

- the secure demo (every node in its enclave of a keystore made by `rlshap security` from
  launch_configs/security_policy.xml, Enforce) explains every step, while an insecure Cyclone DDS
  participant on the same domain decodes none of the suite's samples and its commands change
  nothing (the trajectory equals the plain run's); the plain run is the control: the same
  listener receives there, and a loopback capture contains the payloads in plain text, which the
  secure run's capture does not;
- Enforce refuses a missing or invalid enclave (exit 2, one clear line), Permissive runs without;
- a node whose permissions lack publishing the command topic cannot command;
- a keystore made by sros2's recipe (sros2_keystore.py, with `cryptography`) works unchanged,
  and ours verifies with `openssl smime -verify`.
The capture needs root (a raw socket on the loopback interface)."""

import os
import pathlib
import re
import socket
import subprocess
import sys
import threading
import time

import pytest
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from conftest import RLSHAP, ROOT, TARGET
from ros_types import AccelerationCommand, Explanation, VehicleState
from test_dds_interop import CYCLONE_LOCALHOST, QOS, env

POLICY = ROOT / "launch_configs" / "security_policy.xml"
NODES = ["sim_node", "policy_node", "explainer_node", "monitor_node", "recorder_node"]


@pytest.fixture(scope="module", autouse=True)
def cyclone_localhost():
    os.environ["CYCLONEDDS_URI"] = CYCLONE_LOCALHOST
    yield


def secure_env(domain, keystore, strategy="Enforce", **extra):
    e = env(domain)
    e.update(ROS_SECURITY_ENABLE="true", ROS_SECURITY_STRATEGY=strategy, ROS_SECURITY_KEYSTORE=str(keystore))
    e.update(extra)
    return e


def make_keystore(path, domain):
    r = subprocess.run([RLSHAP, "security", "create-keystore", str(path), "--policy", str(POLICY),
                        "--domain-id", str(domain)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return path


class Capture:
    """Every frame on the loopback interface while running (AF_PACKET raw socket)."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(3))
        self.sock.bind(("lo", 0))
        self.sock.settimeout(0.2)
        self.frames, self.stop = [], False
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self):
        while not self.stop:
            try:
                self.frames.append(self.sock.recv(65535))
            except socket.timeout:
                pass

    def finish(self):
        self.stop = True
        self.thread.join()
        self.sock.close()
        return b"".join(self.frames)


def can_capture():
    try:
        socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(3)).close()
        return True
    except (PermissionError, OSError):
        return False


class Intruder:
    """An insecure Cyclone participant: reads the suite's topics and publishes braking commands
    for every step, over and over."""

    def __init__(self, domain, publish=True):
        self.publish = publish
        self.dp = DomainParticipant(domain)
        self.readers = {name: DataReader(self.dp, Topic(self.dp, f"rt/longicontrol/{name}", ty, qos=QOS), qos=QOS)
                        for name, ty in [("vehicle_state", VehicleState), ("acceleration_command", AccelerationCommand),
                                         ("explanation", Explanation)]}
        self.writer = DataWriter(self.dp, Topic(self.dp, "rt/longicontrol/acceleration_command", AccelerationCommand,
                                                qos=QOS), qos=QOS)
        self.got = {n: 0 for n in self.readers}
        self.sent, self.stop = 0, False
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self):
        while not self.stop:
            for name, r in self.readers.items():
                # Its own commands come back to it locally; only the suite's samples count.
                self.got[name] += sum(1 for s in r.take(N=1000)
                                      if s is not None and getattr(s, "model_id", "") != "intruder")
            for step in range(0, 800, 4) if self.publish else []:
                self.writer.write(AccelerationCommand(episode=0, step=step, action=-1.0, model_id="intruder"))
                self.sent += 1
            time.sleep(0.05)

    def finish(self):
        self.stop = True
        self.thread.join()
        return self.got


def run_demo(launch, domain, tmp, extra_env=None, args=()):
    e = env(domain)
    e["RUST_LOG"] = "info"
    e["PATH"] = f"{TARGET}:{e['PATH']}"
    e.update(extra_env or {})
    bag = tmp / f"bag_{launch.split('.')[0]}"
    t0 = time.time()
    r = subprocess.run([RLSHAP, "launch", str(ROOT / "launch_configs" / launch), f"bag:={bag}", *args],
                       env=e, capture_output=True, text=True, timeout=240)
    return r, time.time() - t0, bag


def returns(log):
    m = re.search(r"done: 1 episode\(s\), returns \[([^\]]+)\]", log)
    assert m, log[-3000:]
    return m.group(1)


def test_secure_demo_explains_every_step_and_an_insecure_participant_gets_nothing(tmp_path):
    domain = 91
    ks = make_keystore(tmp_path / "ks", domain)
    capture = can_capture()
    marker = b"ddpg_longicontrol-"  # in every command and explanation payload of the suite

    # Control: the plain demo with the same listener (not publishing: on a plain domain its
    # commands would be obeyed); it receives, and the payloads are plain on the wire.
    intruder = Intruder(domain, publish=False)
    cap = Capture() if capture else None
    plain, plain_s, _ = run_demo("demo.launch.yaml", domain, tmp_path)
    plain_wire = cap.finish() if cap else b""
    plain_got = intruder.finish()
    assert plain.returncode == 0, plain.stdout[-3000:] + plain.stderr[-3000:]
    assert plain_got["vehicle_state"] > 0 and plain_got["explanation"] > 0, plain_got
    if capture:
        assert marker in plain_wire

    intruder = Intruder(domain)
    cap = Capture() if capture else None
    secure, secure_s, bag = run_demo("secure_demo.launch.yaml", domain, tmp_path, args=[f"keystore:={ks}"])
    secure_wire = cap.finish() if cap else b""
    got = intruder.finish()
    log = secure.stdout + secure.stderr
    assert secure.returncode == 0, log[-3000:]
    for n in NODES:
        assert f"security=enclave /longicontrol/{n} (Enforce)" in log, n
    assert "explanations missing 0" in log, log[-3000:]
    assert re.search(r"stopping: (\d+) explained, 0 dropped", log)
    # The intruder decoded nothing, and its braking commands changed nothing.
    assert got == {"vehicle_state": 0, "acceleration_command": 0, "explanation": 0}, got
    assert intruder.sent > 1000
    assert returns(log) == returns(plain.stdout + plain.stderr)
    # What the nodes say about the intruder: its rejected messages, once per 10 s and node.
    problems = [ln for ln in log.splitlines() if re.search(r"Z\s+(WARN|ERROR) ", ln)]
    other = [ln for ln in problems if "Received an unprotected message" not in ln
             and "unprotected messages rejected" not in ln
             and "WARN outside_background fired" not in ln]  # the monitor's finding, as in the plain demo
    assert not other, other[:10]
    assert 0 < len(problems) < 100, len(problems)
    if capture:
        assert len(secure_wire) > 100_000
        assert marker not in secure_wire
        # The insecure peer's own discovery is plain text (its topic names): the capture sees it.
        assert b"rt/longicontrol/acceleration_command" in secure_wire
    info = subprocess.run([RLSHAP, "bag", "info", str(bag)], capture_output=True, text=True)
    assert "Topic: /longicontrol/explanation" in info.stdout
    print(f"lockstep demo wall time: plain {plain_s:.1f} s, secure {secure_s:.1f} s", file=sys.stderr)


def node(name, e, *args):
    return subprocess.run([str(TARGET / name), *args], env=e, capture_output=True, text=True, timeout=60)


def test_enforce_refuses_a_missing_or_invalid_enclave_permissive_runs_without(tmp_path):
    domain = 92
    ks = make_keystore(tmp_path / "ks", domain)
    r = node("sim_node", secure_env(domain, ks), "--enclave", "/longicontrol/nobody", "--max-steps", "1")
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert "enclave '/longicontrol/nobody'" in line and "Enforce" in line, line
    # No keystore variable at all.
    e = secure_env(domain, ks)
    del e["ROS_SECURITY_KEYSTORE"]
    assert node("sim_node", e, "--max-steps", "1").returncode == 2
    # An enclave whose permissions were edited after signing (the signature no longer matches).
    bad = ks / "enclaves" / "longicontrol" / "sim_node" / "permissions.p7s"
    text = bad.read_text()
    bad.write_text(text.replace("<default>DENY</default>", "<default>ALLOW</default>"))
    r = node("sim_node", secure_env(domain, ks), "--enclave", "/longicontrol/sim_node", "--max-steps", "1")
    assert r.returncode == 2, r.stderr
    assert "enclave /longicontrol/sim_node rejected" in r.stderr.strip().splitlines()[-1]
    # Permissive: runs without security and says so.
    p = subprocess.Popen([str(TARGET / "sim_node"), "--enclave", "/longicontrol/nobody"],
                         env=secure_env(domain, ks, "Permissive"), stderr=subprocess.PIPE, text=True)
    lines = []
    for line in p.stderr:
        lines.append(line)
        if "ROS 2 node up" in line:
            break
    p.terminate()
    p.communicate(timeout=30)
    assert "WITHOUT DDS Security" in "".join(lines)
    assert "security=off (Permissive, no usable enclave)" in lines[-1], lines


def test_a_node_without_publish_rights_on_the_command_topic_cannot_command(tmp_path):
    domain = 93
    ks = make_keystore(tmp_path / "ks", domain)
    # A rogue enclave of the same CA: may read states and previews and write diagnostics, no command.
    rogue_policy = tmp_path / "rogue.xml"
    rogue_policy.write_text(POLICY.read_text().replace('path="/longicontrol/policy_node"', 'path="/rogue"')
                            .replace("<topic>/longicontrol/acceleration_command</topic>\n            <topic>/rosout",
                                     "<topic>/rosout"))
    assert "acceleration_command" not in rogue_policy.read_text().split('path="/rogue"')[1].split("</enclave>")[0]
    r = subprocess.run([RLSHAP, "security", "create-enclave", str(ks), "/rogue", "--policy", str(rogue_policy),
                        "--domain-id", str(domain)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    sim = subprocess.Popen([str(TARGET / "sim_node"), "--enclave", "/longicontrol/sim_node", "--max-steps", "5",
                            "--wait-subscribers", "0", "--match-timeout-s", "0", "--resend-ms", "200"],
                           env=secure_env(domain, ks), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    # The override names the rogue enclave whatever --enclave says.
    rogue = node("policy_node", secure_env(domain, ks, ROS_SECURITY_ENCLAVE_OVERRIDE="/rogue"),
                 "--enclave", "/longicontrol/policy_node")
    time.sleep(4)  # sim_node settles 2 s, then re-sends the unanswered state every 200 ms
    sim.terminate()
    out, _ = sim.communicate(timeout=30)
    assert rogue.returncode == 2, rogue.stderr
    assert "security=enclave /rogue" in rogue.stderr
    assert "acceleration_command" in rogue.stderr.strip().splitlines()[-1]
    assert "not allowed" in rogue.stderr.lower()
    assert "no command yet" in out, out[-2000:]
    assert "done: 0 episode(s)" in out, out[-2000:]


def test_a_keystore_made_by_sros2s_recipe_works_unchanged(tmp_path):
    domain = 94
    ks = tmp_path / "sros2_ks"
    enclaves = ["/longicontrol/sim_node", "/longicontrol/policy_node"]
    r = subprocess.run([sys.executable, str(pathlib.Path(__file__).parent / "sros2_keystore.py"), str(ks), str(domain),
                        *enclaves], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    e = secure_env(domain, ks)
    policy = subprocess.Popen([str(TARGET / "policy_node"), "--enclave", enclaves[1]], env=e,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        sim = node("sim_node", e, "--enclave", enclaves[0], "--max-steps", "50", "--wait-subscribers", "1")
    finally:
        policy.terminate()
        policy.communicate(timeout=30)
    assert sim.returncode == 0, sim.stderr[-3000:]
    assert "security=enclave /longicontrol/sim_node (Enforce)" in sim.stderr
    assert "episode 0 ended at step 50" in sim.stderr, sim.stderr[-3000:]
    # Ours, the other way round: openssl verifies our S/MIME signatures against our CA.
    ours = make_keystore(tmp_path / "ours", domain)
    d = ours / "enclaves" / "longicontrol" / "policy_node"
    for f in ("permissions.p7s", "governance.p7s"):
        v = subprocess.run(["openssl", "smime", "-verify", "-in", str(d / f), "-CAfile",
                            str(ours / "public" / "permissions_ca.cert.pem"), "-text"], capture_output=True, text=True)
        assert v.returncode == 0 and "Verification successful" in v.stderr, v.stderr
