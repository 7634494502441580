"""Shared paths for the Python interop tests. The Rust binaries are built by scripts/test
(release profile) before pytest runs."""

import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
TARGET = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release"
RLSHAP = str(TARGET / "rlshap")
MSGS_DIR = ROOT / "msgs"

sys.path.insert(0, str(pathlib.Path(__file__).parent))
