"""Writes the ONNX regression inputs of this folder with the `onnx` package (deterministic):
every one must be refused with an error naming the file, by every command and node.

    .venv/bin/python tests/regressions/onnx/make.py
"""

import json
import pathlib

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OUT = pathlib.Path(__file__).resolve().parent
FEATURES = ["velocity", "prev_acceleration", "current_speed_limit", "future_speed_limit_1",
            "future_speed_limit_2", "future_distance_1", "future_distance_2"]
META = {"rlshap.feature_names": json.dumps(FEATURES),
        "rlshap.input_min": json.dumps([0, -3, 0, 0, 0, 0, 0]),
        "rlshap.input_max": json.dumps([37, 3, 37, 37, 37, 150, 150]),
        "rlshap.input_normalized": "true"}


def actor(width=7, out=1, inputs=None, meta=True, nan=False, external=False):
    rng = np.random.default_rng(1)
    w0 = rng.normal(0, 0.5, (4, width)).astype(np.float32)
    if nan:
        w0[1, 2] = np.nan
    w1 = rng.normal(0, 0.5, (out, 4)).astype(np.float32)
    inits = [numpy_helper.from_array(w0, "w0"), numpy_helper.from_array(np.zeros(4, np.float32), "b0"),
             numpy_helper.from_array(w1, "w1"), numpy_helper.from_array(np.zeros(out, np.float32), "b1")]
    if external:
        t = inits[0]
        t.ClearField("raw_data")
        t.data_location = TensorProto.EXTERNAL
        for k, v in (("location", "../../../../etc/passwd"), ("offset", "0"), ("length", "64")):
            e = t.external_data.add()
            e.key, e.value = k, v
    nodes = [helper.make_node("Gemm", ["obs", "w0", "b0"], ["z0"], transB=1),
             helper.make_node("Relu", ["z0"], ["a0"]),
             helper.make_node("Gemm", ["a0", "w1", "b1"], ["z1"], transB=1),
             helper.make_node("Tanh", ["z1"], ["action"])]
    ins = [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["N", width])] + (inputs or [])
    g = helper.make_graph(nodes, "actor", ins,
                          [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["N", out])],
                          inits)
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    m.ir_version = 8
    if meta:
        helper.set_model_props(m, META)
    return m.SerializeToString()


def main():
    good = actor()
    files = {
        "truncated.onnx": good[: len(good) * 6 // 10],
        "garbage.onnx": b"\x08" + np.random.default_rng(2).integers(0, 256, 299, np.uint8).tobytes(),
        "input_width_6.onnx": actor(width=6),
        "two_inputs.onnx": actor(inputs=[helper.make_tensor_value_info("h", TensorProto.FLOAT, ["N", 4])]),
        "output_width_2.onnx": actor(out=2),
        "external_data.onnx": actor(external=True),
        "no_metadata.onnx": actor(meta=False),
        "nan_weight.onnx": actor(nan=True),
    }
    for name, data in files.items():
        (OUT / name).write_bytes(data)
        print(name, len(data))


if __name__ == "__main__":
    main()
