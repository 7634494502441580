"""ONNX actors made by other tools: files written by the `onnx` package from known weights,
evaluated by onnxruntime as the reference, loaded by `rlshap explain`; the PyTorch-exported
and SB3-style files committed in tests/data/onnx; exact SHAP against brute-force Shapley;
graphs rlshap must refuse (two inputs) or may only explain with exact/kernel (not a dense
chain)."""

import csv
import io
import json
import pathlib
import subprocess

import numpy as np
import onnx
import onnxruntime as ort
import pytest

from conftest import RLSHAP, ROOT
import onnx_models as om

DATA = ROOT / "tests" / "data" / "onnx"


def states(seed, n):
    rng = np.random.default_rng(seed)
    lo, hi = np.array(om.LO), np.array(om.HI)
    return lo + rng.uniform(0.05, 0.95, (n, 7)) * (hi - lo)


def write_csv(path, rows):
    with open(path, "w") as f:
        f.write(",".join(om.FEATURES) + "\n")
        for r in rows:
            f.write(",".join(repr(float(v)) for v in r) + "\n")


def ort_actions(path, raw, normalized=True):
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    lo, hi = np.array(om.LO), np.array(om.HI)
    x = (raw - lo) / (hi - lo) if normalized else raw
    inp = sess.get_inputs()[0]
    x = x.astype(np.float32)
    if inp.shape[0] == 1:  # a fixed batch of one: row by row
        y = np.concatenate([sess.run(None, {inp.name: r[None, :]})[0] for r in x])
    else:
        y = sess.run(None, {inp.name: x})[0]
    return np.clip(np.asarray(y, np.float64).reshape(len(raw)), -1, 1)


def explain(model, st, bg, method="exact", precision="f64", extra=()):
    r = subprocess.run([RLSHAP, "explain", "--model", str(model), "--states", str(st),
                        "--background", str(bg), "--method", method, "--precision", precision,
                        "--threads", "1", *extra], capture_output=True, text=True, timeout=300)
    return r


def table(text):
    rows = list(csv.DictReader(io.StringIO(text)))
    return rows


CASES = {
    # name: (builder, normalized input)
    "gemm_relu_2x16_tanh": (lambda: om.dense(1, [7, 16, 16, 1], ["relu", "relu", "tanh"]), True),
    "matmul_tanh_3x9": (lambda: om.dense(2, [7, 9, 9, 9, 1], ["tanh", "tanh", "tanh", "tanh"],
                                         style="matmul"), True),
    "gemm_relu_1x40_identity_out": (lambda: om.dense(3, [7, 40, 1], ["relu", "identity"]), True),
    "cleanrl_scaled": (lambda: om.dense(4, [7, 24, 24, 1], ["relu", "relu", "tanh"],
                                        scale=1.5, shift=0.2), True),
    "linear_tanh_one_layer": (lambda: om.dense(9, [7, 1], ["tanh"]), True),
    "fixed_batch_1": (lambda: om.dense(5, [7, 8, 1], ["relu", "tanh"], batch=1), True),
    "raw_inputs": (lambda: om.raw_input_chain(6) + (None,), False),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_dense_chain_matches_onnxruntime_and_brute_force(tmp_path, name):
    build, normalized = CASES[name]
    model, f, layers = build()
    path = tmp_path / f"{name}.onnx"
    onnx.save(model, str(path))
    st, bg = states(10, 3), states(11, 6)
    write_csv(tmp_path / "s.csv", st)
    write_csv(tmp_path / "bg.csv", bg)
    r = explain(path, tmp_path / "s.csv", tmp_path / "bg.csv")
    assert r.returncode == 0, r.stderr
    assert "WARN" not in r.stderr and "ERROR" not in r.stderr, r.stderr
    rows = table(r.stdout)
    # onnxruntime is the reference for the action (f32 evaluation).
    want = ort_actions(path, st, normalized)
    got = np.array([float(x["action"]) for x in rows])
    assert np.max(np.abs(got - want)) <= 2e-6, (got, want)
    # Exact SHAP equals brute-force Shapley values of the same network in f64.
    lo, hi = np.array(om.LO), np.array(om.HI)
    nx, nb = (st - lo) / (hi - lo), (bg - lo) / (hi - lo)
    for x, row in zip(nx, rows):
        phi, base, fx = om.brute_force_shapley(f, x, nb)
        got_phi = np.array([float(row[f"shap_{n}"]) for n in om.FEATURES])
        assert np.max(np.abs(got_phi - phi)) <= 1e-6, (name, got_phi, phi)
        assert abs(float(row["base_value"]) - base) <= 1e-6
        assert abs(float(row["residual"])) <= 1e-9
    # DeepSHAP works on every dense chain and follows shap's DeepExplainer rule; kernel too.
    for method in ("deep", "kernel"):
        r = explain(path, tmp_path / "s.csv", tmp_path / "bg.csv", method=method)
        assert r.returncode == 0, r.stderr
        for x, row in zip(nx, table(r.stdout)):
            assert abs(float(row["residual"])) <= 1e-6
            if method == "deep" and layers is not None:
                want = om.deep_rescale(layers, x, nb)
                got_phi = np.array([float(row[f"shap_{n}"]) for n in om.FEATURES])
                assert np.max(np.abs(got_phi - want)) <= 1e-6, (name, got_phi, want)


def test_graph_that_is_not_a_dense_chain(tmp_path):
    model, _ = om.residual(7)
    path = tmp_path / "residual.onnx"
    onnx.save(model, str(path))
    st, bg = states(12, 2), states(13, 5)
    write_csv(tmp_path / "s.csv", st)
    write_csv(tmp_path / "bg.csv", bg)
    # Exact through tract, against brute force over onnxruntime's evaluations (both f32).
    r = explain(path, tmp_path / "s.csv", tmp_path / "bg.csv", precision="f32")
    assert r.returncode == 0, r.stderr
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])

    def f(xn):
        return np.clip(sess.run(None, {"obs": np.asarray(xn, np.float32)})[0][:, 0]
                       .astype(np.float64), -1, 1)

    lo, hi = np.array(om.LO), np.array(om.HI)
    for x, row in zip((st - lo) / (hi - lo), table(r.stdout)):
        phi, base, fx = om.brute_force_shapley(f, x, (bg - lo) / (hi - lo))
        got = np.array([float(row[f"shap_{n}"]) for n in om.FEATURES])
        assert np.max(np.abs(got - phi)) <= 2e-6, (got, phi)
        assert abs(float(row["action"]) - fx) <= 1e-6
    r = explain(path, tmp_path / "s.csv", tmp_path / "bg.csv", method="kernel")
    assert r.returncode == 0, r.stderr
    # DeepSHAP is refused, naming the node.
    r = explain(path, tmp_path / "s.csv", tmp_path / "bg.csv", method="deep")
    assert r.returncode == 2, r.stderr
    assert "node 'gate' (Sigmoid)" in r.stderr and str(path) in r.stderr, r.stderr
    # A fixed batch of 1 through tract as well.
    m1, _ = om.residual(7, batch=1)
    onnx.save(m1, str(tmp_path / "r1.onnx"))
    r1 = explain(tmp_path / "r1.onnx", tmp_path / "s.csv", tmp_path / "bg.csv", precision="f32")
    assert r1.returncode == 0, r1.stderr
    r0 = explain(path, tmp_path / "s.csv", tmp_path / "bg.csv", precision="f32")
    a = [[float(v) for v in row.values()] for row in table(r0.stdout)]
    b = [[float(v) for v in row.values()] for row in table(r1.stdout)]
    assert np.max(np.abs(np.array(a) - np.array(b))) <= 1e-6


def test_two_inputs_are_refused(tmp_path):
    model, _ = om.two_inputs(8)
    path = tmp_path / "two.onnx"
    onnx.save(model, str(path))
    write_csv(tmp_path / "s.csv", states(1, 2))
    r = explain(path, tmp_path / "s.csv", tmp_path / "s.csv")
    assert r.returncode == 2
    assert str(path) in r.stderr and "2 inputs (obs, bias_in)" in r.stderr, r.stderr


def test_missing_metadata_says_what_to_add(tmp_path):
    model, _, _ = om.dense(1, [7, 4, 1], ["relu", "tanh"])
    del model.metadata_props[:]
    path = tmp_path / "bare.onnx"
    onnx.save(model, str(path))
    write_csv(tmp_path / "s.csv", states(1, 2))
    r = explain(path, tmp_path / "s.csv", tmp_path / "s.csv")
    assert r.returncode == 2
    assert "'rlshap.feature_names' is missing" in r.stderr and "bare.onnx.json" in r.stderr
    # The sidecar is enough.
    (tmp_path / "bare.onnx.json").write_text(json.dumps({
        "feature_names": om.FEATURES, "input_min": om.LO, "input_max": om.HI,
        "input_normalized": True}))
    r = explain(path, tmp_path / "s.csv", tmp_path / "s.csv")
    assert r.returncode == 0, r.stderr


def test_export_is_read_by_onnxruntime(tmp_path):
    out = tmp_path / "shipped.onnx"
    r = subprocess.run([RLSHAP, "export-onnx", str(ROOT / "models/ddpg_longicontrol.safetensors"),
                        str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    m = onnx.load(str(out))
    onnx.checker.check_model(m)
    props = {p.key: p.value for p in m.metadata_props}
    assert json.loads(props["rlshap.feature_names"]) == om.FEATURES
    st = states(3, 20)
    write_csv(tmp_path / "s.csv", st)
    want = ort_actions(out, st)
    # The native actor's actions, from `rlshap explain` on the safetensors file.
    r = explain(ROOT / "models/ddpg_longicontrol.safetensors", tmp_path / "s.csv",
                tmp_path / "s.csv", method="baseline", precision="f32")
    assert r.returncode == 0, r.stderr
    got = np.array([float(x["action"]) for x in table(r.stdout)])
    assert np.max(np.abs(got - want)) <= 2e-6


@pytest.mark.parametrize("name", ["torch_cleanrl_actor", "sb3_td3_actor"])
def test_committed_files_from_pytorch(tmp_path, name):
    path = DATA / f"{name}.onnx"
    ref = json.loads((DATA / f"{name}.reference.json").read_text())
    st = np.array(ref["states_raw"])
    write_csv(tmp_path / "s.csv", st)
    want = ort_actions(path, st, ref["input_normalized"])
    assert np.max(np.abs(want - np.clip(ref["torch_actions"], -1, 1))) <= 1e-5
    for method in ("exact", "deep"):
        r = explain(path, tmp_path / "s.csv", tmp_path / "s.csv", method=method)
        assert r.returncode == 0, r.stderr
        rows = table(r.stdout)
        got = np.array([float(x["action"]) for x in rows])
        assert np.max(np.abs(got - want)) <= 2e-6
        assert max(abs(float(x["residual"])) for x in rows) <= 1e-9
