"""ROS 2 Jazzy's own launch library run from a source checkout, as `ros2 launch` runs it.

No ROS install is needed: `launch` and `launch_yaml` are pure Python (their dependencies PyYAML,
lark and osrf-pycommon come from PyPI, see scripts/setup-test-deps). What an install would
provide is made here in a temporary prefix:

- the grammar file, found by `launch` through `ament_index_python` in an `AMENT_PREFIX_PATH`
  prefix (`share/ament_index/resource_index/packages/launch` + `share/launch/frontend/grammar.lark`);
- `ament_index_python` itself: the checkout in RLSHAP_AMENT_INDEX (ament/ament_index, jazzy) if
  given, else a minimal module that looks packages up in that prefix the same way;
- `launch_yaml`'s entry point (`launch.frontend.parser: yaml = launch_yaml:Parser`) as a
  `.dist-info` on PYTHONPATH.

Used by tests/python/test_jazzy_launch.py (end to end) and nodes/launch/tests/corpus/generate.py
(the expected command lines). As a script, run inside that environment (see `environment`):

    python jazzy_launch.py run FILE [name:=value ...]          # like `ros2 launch FILE ...`
    python jazzy_launch.py argv OUT.json FILE [name:=value ...] # also record every command line
"""

import json
import os
import pathlib
import shutil
import subprocess
import sys

ENV_VAR = "RLSHAP_ROS2_LAUNCH"
AMENT_ENV_VAR = "RLSHAP_AMENT_INDEX"
HOW_TO_GET = (
    f"set {ENV_VAR} to a checkout of ros2/launch at Jazzy "
    "(git clone -b jazzy https://github.com/ros2/launch; 3.4.3 was used), and optionally "
    f"{AMENT_ENV_VAR} to ament/ament_index (-b jazzy); the Python packages PyYAML, lark and "
    "osrf-pycommon come from ./scripts/setup-test-deps"
)

AMENT_SHIM = '''"""Minimal ament_index_python for running ros2/launch from source (rlshap tests)."""
import os


class PackageNotFoundError(KeyError):
    pass


def get_package_prefix(package_name):
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        marker = os.path.join(prefix, "share", "ament_index", "resource_index", "packages", package_name)
        if prefix and os.path.isfile(marker):
            return prefix
    raise PackageNotFoundError(f"package '{package_name}' not found in AMENT_PREFIX_PATH")


def get_package_share_directory(package_name, print_warning=True):
    return os.path.join(get_package_prefix(package_name), "share", package_name)
'''


def checkout():
    """The ros2/launch checkout named by RLSHAP_ROS2_LAUNCH, or None."""
    p = os.environ.get(ENV_VAR)
    if p and (pathlib.Path(p) / "launch" / "launch" / "__init__.py").is_file():
        return pathlib.Path(p)
    return None


def library_version(src):
    """(version from launch/package.xml, git commit or None)."""
    text = (src / "launch" / "package.xml").read_text()
    version = text.split("<version>", 1)[1].split("</version>", 1)[0]
    try:
        commit = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True,
                                text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = None
    return version, commit


def environment(src, work):
    """The environment variables that make `import launch` work from checkout `src`."""
    work = pathlib.Path(work)
    prefix = work / "prefix"
    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / "launch"
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text("")
    grammar = prefix / "share" / "launch" / "frontend" / "grammar.lark"
    grammar.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(src / "launch" / "share" / "launch" / "frontend" / "grammar.lark", grammar)
    site = work / "site"
    dist = site / "launch_yaml_entry_point-0.dist-info"
    dist.mkdir(parents=True, exist_ok=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: launch-yaml-entry-point\nVersion: 0\n")
    (dist / "entry_points.txt").write_text("[launch.frontend.parser]\nyaml = launch_yaml:Parser\n")
    paths = [str(src / "launch"), str(src / "launch_yaml"), str(site)]
    ament = os.environ.get(AMENT_ENV_VAR)
    if ament and (pathlib.Path(ament) / "ament_index_python" / "ament_index_python").is_dir():
        paths.append(str(pathlib.Path(ament) / "ament_index_python"))
    else:
        shim = site / "ament_index_python"
        shim.mkdir(exist_ok=True)
        (shim / "__init__.py").write_text("")
        (shim / "packages.py").write_text(AMENT_SHIM)
    return {
        "PYTHONPATH": os.pathsep.join(paths),
        "AMENT_PREFIX_PATH": str(prefix),
        "PYTHONDONTWRITEBYTECODE": "1",
    }


def _launch(path, argv, record=None):
    """What `ros2 launch` does (ros2launch.api.launch_a_launch_file), optionally recording the
    command line and added environment of every process started."""
    import launch
    from launch.actions import IncludeLaunchDescription, RegisterEventHandler
    from launch.event_handlers import OnProcessStart
    from launch.launch_description_sources import AnyLaunchDescriptionSource

    args = [tuple(a.split(":=", 1)) for a in argv]
    service = launch.LaunchService(argv=argv, noninteractive=True)
    actions = []
    if record is not None:
        base = dict(os.environ)

        def started(event, context):
            added = {k: v for k, v in (event.env or {}).items() if base.get(k) != v}
            record.append({"name": event.process_name, "cmd": list(event.cmd), "env": added})

        actions.append(RegisterEventHandler(OnProcessStart(on_start=started)))
    actions.append(IncludeLaunchDescription(AnyLaunchDescriptionSource(str(path)),
                                            launch_arguments=args))
    service.include_launch_description(launch.LaunchDescription(actions))
    return service.run()


def main(argv):
    if argv[:1] == ["run"]:
        return _launch(argv[1], argv[2:])
    if argv[:1] == ["argv"]:
        record = []
        code = _launch(argv[2], argv[3:], record)
        pathlib.Path(argv[1]).write_text(json.dumps({"code": code, "processes": record}))
        return code
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
