#!/usr/bin/env python3
"""Generates expected.json: the command lines that ROS 2 Jazzy's own launch library makes of
every case in cases.json (launch snippets and the shipped launch files with default, overridden
and empty arguments). The Rust test nodes/launch/tests/corpus.rs checks `rlshap launch` against
it, so CI needs neither the library nor the network.

Each case really runs under Jazzy's LaunchService, as `ros2 launch FILE name:=value` would run
it, with every program replaced by a script that sleeps 0.3 s; the command line and added
environment of each started process come from launch's ProcessStarted events. A case that
launch rejects (parse error, failed substitution, type error) is recorded as not ok.

    python3 -m venv /tmp/v && /tmp/v/bin/pip install PyYAML lark osrf-pycommon
    git clone -b jazzy https://github.com/ros2/launch /tmp/ros2-launch
    RLSHAP_ROS2_LAUNCH=/tmp/ros2-launch /tmp/v/bin/python nodes/launch/tests/corpus/generate.py
"""

import json
import os
import pathlib
import platform
import subprocess
import sys
import tempfile

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[3]
sys.path.insert(0, str(ROOT / "tests" / "python"))
import jazzy_launch  # noqa: E402

PROGRAMS = ["prog", "sim_node", "policy_node", "explainer_node", "recorder_node", "monitor_node"]


def main():
    src = jazzy_launch.checkout()
    if src is None:
        sys.exit(jazzy_launch.HOW_TO_GET)
    spec = json.loads((HERE / "cases.json").read_text())
    version, commit = jazzy_launch.library_version(src)
    import lark
    import osrf_pycommon  # noqa: F401
    import yaml
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        env = dict(os.environ)
        env.update(jazzy_launch.environment(src, tmp / "jazzy"))
        env.update(spec["env"])
        for k in [k for k in env if k.startswith("RLSHAP_CORPUS_UNSET")]:
            del env[k]
        bindir = tmp / "bin"
        bindir.mkdir()
        for p in PROGRAMS:
            (bindir / p).write_text("#!/bin/sh\nsleep 0.3\n")
            (bindir / p).chmod(0o755)
        env["PATH"] = f"{bindir}{os.pathsep}{env['PATH']}"
        env["ROS_LOG_DIR"] = str(tmp / "log")
        for i, case in enumerate(spec["cases"]):
            if "path" in case:
                file = ROOT / case["path"]
            else:
                file = tmp / f"case{i}.launch.yaml"
                file.write_text(case["text"])
            out = tmp / f"case{i}.json"
            argv = [f"{k}:={v}" for k, v in case["args"]]
            p = subprocess.run([sys.executable, str(ROOT / "tests" / "python" / "jazzy_launch.py"),
                                "argv", str(out), str(file), *argv],
                               env=env, cwd=ROOT, capture_output=True, text=True, timeout=60)
            rec = json.loads(out.read_text()) if out.exists() else {"code": p.returncode, "processes": []}
            r = {"name": case["name"], "ok": rec["code"] == 0 and p.returncode == 0}
            if r["ok"]:
                r["processes"] = [{"cmd": x["cmd"], "env": x["env"]} for x in rec["processes"]]
            else:
                lines = (p.stderr + p.stdout).splitlines()
                first = next((i for i, ln in enumerate(lines) if "[ERROR]" in ln), None)
                # The first error line, and the exception under "Caught multiple exceptions".
                r["error"] = " ".join(ln.strip() for ln in lines[first:first + 2]) if first is not None \
                    else f"exit {p.returncode}"
            results.append(r)
            print(f"{'ok ' if r['ok'] else 'ERR'} {case['name']}: "
                  f"{r.get('processes', r.get('error'))}", file=sys.stderr)
    provenance = {
        "library": f"ros2/launch {version} (launch + launch_yaml, branch jazzy)",
        "commit": commit,
        "python": platform.python_version(),
        "PyYAML": yaml.__version__,
        "lark": lark.__version__,
        "ament_index_python": "the checkout in RLSHAP_AMENT_INDEX" if os.environ.get(jazzy_launch.AMENT_ENV_VAR)
        else "tests/python/jazzy_launch.py's minimal module",
        "generated_by": "nodes/launch/tests/corpus/generate.py",
        "command": f"{jazzy_launch.ENV_VAR}=<checkout of ros2/launch> python nodes/launch/tests/corpus/generate.py",
    }
    (HERE / "expected.json").write_text(json.dumps({"provenance": provenance, "results": results}, indent=1) + "\n")


if __name__ == "__main__":
    main()
