"""The Rust message package agrees with independent implementations: RIHS01 type hashes and
ros2msg schemas as the `rosbags` package computes and parses them."""

import json
import subprocess

from rosbags.typesys import Stores, get_typestore, get_types_from_msg

from conftest import RLSHAP, MSGS_DIR


def rust_types():
    out = subprocess.run([RLSHAP, "msgs", "--json"], check=True, capture_output=True, text=True).stdout
    return [json.loads(line) for line in out.splitlines()]


def test_hashes_match_rosbags():
    store = get_typestore(Stores.ROS2_JAZZY)
    ours = {}
    for name in ["VehicleState", "SpeedLimitPreview", "AccelerationCommand", "Explanation", "MonitorEvent"]:
        text = (MSGS_DIR / "msg" / f"{name}.msg").read_text()
        ours.update(get_types_from_msg(text, f"longicontrol_msgs/msg/{name}"))
    store.register(ours)
    types = rust_types()
    assert len(types) == 11
    for t in types:
        assert t["hash"] == store.hash_rihs01(t["type"]), t["type"]


def test_schemas_parse_in_rosbags_and_define_the_same_fields():
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    for t in rust_types():
        # rosbags reads an MCAP schema exactly like this: root text plus MSG: sections.
        store = get_typestore(Stores.EMPTY)
        sections = t["schema"].split("=" * 80 + "\n")
        defs = {}
        defs.update(get_types_from_msg(sections[0], t["type"]))
        for sec in sections[1:]:
            head, body = sec.split("\n", 1)
            assert head.startswith("MSG: ")
            pkg, name = head[5:].split("/")
            defs.update(get_types_from_msg(body, f"{pkg}/msg/{name}"))
        store.register(defs)
        if t["type"].startswith("longicontrol_msgs"):
            assert store.hash_rihs01(t["type"]) == t["hash"]
        else:
            # Standard types: same fields as rosbags' own Jazzy definitions.
            assert store.fielddefs[t["type"]][1] == jazzy.fielddefs[t["type"]][1], t["type"]
