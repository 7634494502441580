"""A Cyclone DDS participant that receives the suite's topics and prints the steps it got as
JSON (run by test_hosts.py inside a network namespace of its own).

Usage: cyclone_listen.py DOMAIN TIMEOUT_S OUT.json"""

import json
import sys
import time

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from ros_types import AccelerationCommand, Explanation, SpeedLimitPreview, VehicleState

QOS = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepLast(10000),
          Policy.Durability.Volatile)


def main():
    domain, timeout, out = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
    dp = DomainParticipant(domain)
    readers = {name: DataReader(dp, Topic(dp, f"rt/longicontrol/{name}", ty, qos=QOS), qos=QOS)
               for name, ty in [("vehicle_state", VehicleState), ("speed_limit_preview", SpeedLimitPreview),
                                ("acceleration_command", AccelerationCommand), ("explanation", Explanation)]}
    got = {name: [] for name in readers}
    terminal = None
    ready = time.time()
    print("listening", flush=True)
    end = time.time() + timeout
    while time.time() < end:
        for name, r in readers.items():
            for s in r.take(N=1000):
                if s is None:
                    continue
                got[name].append(s.step)
                if name == "vehicle_state" and (s.terminated or s.truncated):
                    terminal = s.step
        if terminal is not None and len(got["explanation"]) >= terminal:
            break
        time.sleep(0.02)
    with open(out, "w") as f:
        json.dump({"terminal": terminal, "steps": got, "seconds": time.time() - ready}, f)


if __name__ == "__main__":
    main()
