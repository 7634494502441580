"""ONNX actors written with the `onnx` package from known (seeded) weights, for the tests of
rlshap's ONNX loader (test_onnx.py). Each builder returns the model and a numpy function of
the same network in float64 (the weights widened), so SHAP values can be checked against a
brute-force Shapley computation."""

import json

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

FEATURES = ["velocity", "prev_acceleration", "current_speed_limit", "future_speed_limit_1",
            "future_speed_limit_2", "future_distance_1", "future_distance_2"]
UNITS = ["m/s", "m/s^2", "m/s", "m/s", "m/s", "m", "m"]
LO = [0.0, -3.0, 0.0, 0.0, 0.0, 0.0, 0.0]
HI = [37.0, 3.0, 37.0, 37.0, 37.0, 150.0, 150.0]
OPSET = 17


def metadata(model, normalized=True, extra=None):
    props = {
        "rlshap.feature_names": json.dumps(FEATURES),
        "rlshap.feature_units": json.dumps(UNITS),
        "rlshap.input_min": json.dumps(LO),
        "rlshap.input_max": json.dumps(HI),
        "rlshap.input_normalized": "true" if normalized else "false",
    }
    props.update(extra or {})
    helper.set_model_props(model, props)
    return model


def _finish(graph, normalized=True, extra=None):
    m = helper.make_model(graph, producer_name="onnx-test",
                          opset_imports=[helper.make_opsetid("", OPSET)])
    m.ir_version = 8
    metadata(m, normalized, extra)
    onnx.checker.check_model(m)
    return m


def _io(batch="N", width=7, name="obs"):
    return helper.make_tensor_value_info(name, TensorProto.FLOAT, [batch, width])


def _weights(rng, widths):
    ws = []
    for a, b in zip(widths[:-1], widths[1:]):
        ws.append((rng.normal(0, 1.5 / np.sqrt(a), (b, a)).astype(np.float32),
                   rng.normal(0, 0.3, b).astype(np.float32)))
    return ws


ACT = {"relu": lambda z: np.maximum(z, 0.0), "tanh": np.tanh, "identity": lambda z: z}


def dense(seed, widths, acts, style="gemm", scale=None, shift=None, batch="N"):
    """A chain: Gemm (transB=1, PyTorch's export) or MatMul + Add per layer, activation per
    layer ('relu', 'tanh', 'identity'), optional CleanRL-style `* scale + shift` at the end."""
    rng = np.random.default_rng(seed)
    ws = _weights(rng, widths)
    nodes, inits, cur = [], [], "obs"
    for i, ((w, b), act) in enumerate(zip(ws, acts)):
        inits += [numpy_helper.from_array(w if style == "gemm" else w.T.copy(), f"w{i}"),
                  numpy_helper.from_array(b, f"b{i}")]
        if style == "gemm":
            nodes.append(helper.make_node("Gemm", [cur, f"w{i}", f"b{i}"], [f"z{i}"], transB=1,
                                          name=f"fc{i}"))
        else:
            nodes.append(helper.make_node("MatMul", [cur, f"w{i}"], [f"m{i}"], name=f"mm{i}"))
            nodes.append(helper.make_node("Add", [f"m{i}", f"b{i}"], [f"z{i}"], name=f"add{i}"))
        cur = f"z{i}"
        if act != "identity":
            nodes.append(helper.make_node(act.capitalize(), [cur], [f"a{i}"], name=f"{act}{i}"))
            cur = f"a{i}"
    if scale is not None:
        inits += [numpy_helper.from_array(np.array([scale], np.float32), "scale"),
                  numpy_helper.from_array(np.array([shift], np.float32), "shift")]
        nodes += [helper.make_node("Mul", [cur, "scale"], ["scaled"], name="action_scale"),
                  helper.make_node("Add", ["scaled", "shift"], ["shifted"], name="action_bias")]
        cur = "shifted"
    nodes.append(helper.make_node("Identity", [cur], ["action"], name="out"))
    g = helper.make_graph(nodes, "actor", [_io(batch)],
                          [helper.make_tensor_value_info("action", TensorProto.FLOAT,
                                                         [batch, 1])], inits)
    w64 = [(w.astype(np.float64), b.astype(np.float64)) for w, b in ws]

    layers = [(w, b, act) for (w, b), act in zip(w64, acts)]
    if scale is not None:
        s, t = np.float64(np.float32(scale)), np.float64(np.float32(shift))
        layers.append((np.array([[s]]), np.array([t]), "identity"))
    if not (acts[-1] == "tanh" and (scale is None or abs(s) + abs(t) <= 1)):
        # rlshap's clip of an unbounded output: relu(y + 1) - relu(y - 1) - 1.
        layers += [(np.array([[1.0], [1.0]]), np.array([1.0, -1.0]), "relu"),
                   (np.array([[1.0, -1.0]]), np.array([-1.0]), "identity")]

    def f(x):
        h = np.asarray(x, np.float64)
        for w, b, act in layers:
            h = ACT[act](h @ w.T + b)
        return h[..., 0]

    return _finish(g), f, layers


def raw_input_chain(seed):
    """A chain that normalizes inside the graph (Sub, Div) and takes raw values."""
    rng = np.random.default_rng(seed)
    (w0, b0), (w1, b1) = _weights(rng, [7, 12, 1])
    lo = np.array(LO, np.float32)
    span = (np.array(HI) - np.array(LO)).astype(np.float32)
    inits = [numpy_helper.from_array(lo, "lo"), numpy_helper.from_array(span, "span"),
             numpy_helper.from_array(w0, "w0"), numpy_helper.from_array(b0, "b0"),
             numpy_helper.from_array(w1, "w1"), numpy_helper.from_array(b1, "b1")]
    nodes = [helper.make_node("Sub", ["obs", "lo"], ["c"]),
             helper.make_node("Div", ["c", "span"], ["n"]),
             helper.make_node("Gemm", ["n", "w0", "b0"], ["z0"], transB=1),
             helper.make_node("Tanh", ["z0"], ["a0"]),
             helper.make_node("Gemm", ["a0", "w1", "b1"], ["z1"], transB=1),
             helper.make_node("Tanh", ["z1"], ["action"])]
    g = helper.make_graph(nodes, "actor", [_io()],
                          [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["N", 1])],
                          inits)

    def f(x_norm):
        h = np.tanh(np.asarray(x_norm, np.float64) @ w0.T.astype(np.float64) + b0)
        return np.tanh(h @ w1.T.astype(np.float64) + b1)[..., 0]

    return _finish(g, normalized=False), f


def residual(seed, batch="N"):
    """Not a dense chain: a skip connection (Add of two branches) and a Sigmoid gate."""
    rng = np.random.default_rng(seed)
    (w0, b0), (w1, b1), (w2, b2) = _weights(rng, [7, 7, 7, 1])
    inits = [numpy_helper.from_array(w0, "w0"), numpy_helper.from_array(b0, "b0"),
             numpy_helper.from_array(w1, "w1"), numpy_helper.from_array(b1, "b1"),
             numpy_helper.from_array(w2, "w2"), numpy_helper.from_array(b2, "b2")]
    nodes = [helper.make_node("Gemm", ["obs", "w0", "b0"], ["z0"], transB=1, name="fc0"),
             helper.make_node("Sigmoid", ["z0"], ["g0"], name="gate"),
             helper.make_node("Mul", ["g0", "obs"], ["h0"], name="gated"),
             helper.make_node("Gemm", ["h0", "w1", "b1"], ["z1"], transB=1, name="fc1"),
             helper.make_node("Relu", ["z1"], ["a1"], name="relu1"),
             helper.make_node("Add", ["a1", "obs"], ["r1"], name="skip"),
             helper.make_node("Gemm", ["r1", "w2", "b2"], ["z2"], transB=1, name="fc2"),
             helper.make_node("Tanh", ["z2"], ["action"], name="tanh2")]
    g = helper.make_graph(nodes, "actor", [_io(batch)],
                          [helper.make_tensor_value_info("action", TensorProto.FLOAT,
                                                         [batch, 1])], inits)
    return _finish(g), None


def two_inputs(seed):
    rng = np.random.default_rng(seed)
    (w0, b0), = _weights(rng, [7, 1])
    inits = [numpy_helper.from_array(w0, "w0"), numpy_helper.from_array(b0, "b0")]
    nodes = [helper.make_node("Gemm", ["obs", "w0", "b0"], ["z0"], transB=1),
             helper.make_node("Add", ["z0", "bias_in"], ["action"])]
    g = helper.make_graph(nodes, "actor",
                          [_io(), helper.make_tensor_value_info("bias_in", TensorProto.FLOAT,
                                                                ["N", 1])],
                          [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["N", 1])],
                          inits)
    return _finish(g), None


GRAD = {"relu": lambda z, a: (a > 0).astype(np.float64), "tanh": lambda z, a: 1 - a * a,
        "identity": lambda z, a: np.ones_like(z)}


def deep_rescale(layers, x, bg, eps=1e-6):
    """shap's DeepExplainer rule for a dense network: per background row the DeepLIFT rescale
    multipliers (the gradient at the background row where |z_x - z_b| < eps), averaged."""
    phi = np.zeros(len(x))
    for b in np.asarray(bg, np.float64):
        zs, axs, abs_ = [], [np.asarray(x, np.float64)], [b]
        for w, c, act in layers:
            zx, zb = axs[-1] @ w.T + c, abs_[-1] @ w.T + c
            zs.append((zx, zb))
            axs.append(ACT[act](zx))
            abs_.append(ACT[act](zb))
        g = np.ones(1)
        for l in range(len(layers) - 1, -1, -1):
            w, _, act = layers[l]
            zx, zb = zs[l]
            dz = zx - zb
            ratio = np.divide(axs[l + 1] - abs_[l + 1], dz, out=np.zeros_like(dz),
                              where=np.abs(dz) >= eps)
            m = np.where(np.abs(dz) >= eps, ratio, GRAD[act](zb, abs_[l + 1]))
            if act == "identity":
                m = np.ones_like(dz)
            g = (g * m) @ w
        phi += (np.asarray(x) - b) * g
    return phi / len(bg)


def brute_force_shapley(f, x, bg):
    """Interventional Shapley values of f at x against background rows bg (uniform weights),
    by enumerating every coalition with the textbook weights."""
    from itertools import combinations
    from math import factorial
    m = len(x)
    x = np.asarray(x, np.float64)
    bg = np.asarray(bg, np.float64)

    def v(s):
        rows = bg.copy()
        rows[:, list(s)] = x[list(s)]
        return float(np.mean(f(rows)))

    phi = np.zeros(m)
    values = {}
    for k in range(m + 1):
        for s in combinations(range(m), k):
            values[s] = v(s)
    for i in range(m):
        for k in range(m):
            w = factorial(k) * factorial(m - k - 1) / factorial(m)
            for s in combinations([j for j in range(m) if j != i], k):
                phi[i] += w * (values[tuple(sorted(s + (i,)))] - values[s])
    return phi, values[()], values[tuple(range(m))]
