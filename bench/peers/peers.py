"""Peer timings for rlshap's exact SHAP figures, one thread, on this machine.

Same network, states and background as rlshap's `core/shap/examples/timing.rs peers`:
the shipped actor (models/ddpg_longicontrol.safetensors, 7 -> 256 -> 256 -> 1, f32),
* uniform: states and a K = 100 background uniform in [0, 1)^7 (the normalized input space;
  every feature of every state differs from every background row, so nothing can be skipped);
* driving: the normalized states of the explanations recorded in bags/paper_route and the
  model's stored background (K = 100).
Peers: a numpy (OpenBLAS, f32) brute force over all 2^M - 1 non-empty coalitions x K rows in
one batch per state, and shap.ExactExplainer with an Independent masker over the same
background. Prints CPU and wall ms/state (medians of repeats) and the BLAS kernel threadpoolctl reports.

Run (one BLAS thread; OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE unset so that OpenBLAS picks
its kernel for this CPU, or OPENBLAS_CORETYPE=Haswell for its AVX2 kernel):
  env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE OPENBLAS_NUM_THREADS=1 \
      bench/peers/.venv/bin/python bench/peers/peers.py
"""

import argparse
import json
import pathlib
import statistics
import struct
import time

import numpy as np
import threadpoolctl

ROOT = pathlib.Path(__file__).resolve().parents[2]


def load_safetensors(path):
    raw = path.read_bytes()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8 : 8 + n])
    data = raw[8 + n :]
    meta = header.pop("__metadata__", {})
    dtypes = {"F32": np.float32, "F64": np.float64}
    tensors = {}
    for name, t in header.items():
        s, e = t["data_offsets"]
        tensors[name] = np.frombuffer(data[s:e], dtype=dtypes[t["dtype"]]).reshape(t["shape"])
    return tensors, meta


class Actor:
    """tanh(out(relu(l2(relu(l1(x)))))) in f32, the rlshap-actor-v1 layout."""

    def __init__(self, t):
        self.w1, self.b1 = t["actor.l1.weight"].T.copy(), t["actor.l1.bias"]
        self.w2, self.b2 = t["actor.l2.weight"].T.copy(), t["actor.l2.bias"]
        self.w3, self.b3 = t["actor.out.weight"].T.copy(), t["actor.out.bias"]

    def __call__(self, x):
        x = np.asarray(x, dtype=np.float32)
        h = np.maximum(x @ self.w1 + self.b1, 0.0)
        h = np.maximum(h @ self.w2 + self.b2, 0.0)
        return np.tanh(h @ self.w3 + self.b3)[:, 0]


def shapley_weights(m):
    from math import factorial

    return np.array([factorial(s) * factorial(m - s - 1) / factorial(m) for s in range(m)])


class BruteForce:
    """All 2^M - 1 non-empty coalitions x K rows through the network in one batch."""

    def __init__(self, f, bg, weights):
        self.f, self.bg, self.w = f, bg.astype(np.float32), weights / weights.sum()
        m = bg.shape[1]
        self.m = m
        masks = np.arange(1, 1 << m)
        self.masks = ((masks[:, None] >> np.arange(m)) & 1).astype(bool)
        self.v_empty = float(self.f(self.bg) @ self.w)
        self.ws = shapley_weights(m)

    def explain(self, x):
        m, k = self.m, len(self.bg)
        x = np.asarray(x, dtype=np.float32)
        rows = np.where(self.masks[:, None, :], x[None, None, :], self.bg[None, :, :])
        out = self.f(rows.reshape(-1, m)).reshape(-1, k).astype(np.float64)
        v = np.empty(1 << m)
        v[0] = self.v_empty
        v[1:] = out @ self.w
        phi = np.zeros(m)
        idx = np.arange(1 << m)
        size = np.array([bin(i).count("1") for i in idx])
        for j in range(m):
            without = idx[(idx >> j) & 1 == 0]
            phi[j] = np.sum(self.ws[size[without]] * (v[without | (1 << j)] - v[without]))
        return phi


def bag_states():
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = ROOT / "bags/paper_route/paper_route_0.mcap"
    rows = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            if channel.topic.endswith("/explanation"):
                rows[msg.step] = list(msg.feature_values_normalized)
    return np.array([rows[s] for s in sorted(rows)])


def per_state_ms(fn, states, repeats):
    """Median CPU and wall ms/state over `repeats` passes (CPU time is robust to a shared
    machine; the BLAS runs on this one thread)."""
    cpu, wall = [], []
    for _ in range(repeats):
        c, t = time.process_time(), time.perf_counter()
        for x in states:
            fn(x)
        cpu.append((time.process_time() - c) * 1e3 / len(states))
        wall.append((time.perf_counter() - t) * 1e3 / len(states))
    return statistics.median(cpu), statistics.median(wall)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--uniform-states", type=int, default=20)
    ap.add_argument("--driving-every", type=int, default=5, help="use every Nth bag state")
    ap.add_argument("--check", action="store_true", help="brute force == shap (max |diff|)")
    args = ap.parse_args()

    import shap

    threadpoolctl.threadpool_limits(1)
    for info in threadpoolctl.threadpool_info():
        print(
            f"blas: {info.get('internal_api')} {info.get('version')} "
            f"kernel={info.get('architecture')} threads={info.get('num_threads')}"
        )
    t, meta = load_safetensors(ROOT / "models/ddpg_longicontrol.safetensors")
    f = Actor(t)
    lo = np.array(json.loads(meta["input_min"]))
    hi = np.array(json.loads(meta["input_max"]))
    stored = (t["background.states"] - lo) / (hi - lo)
    w_stored = t.get("background.weights", np.ones(len(stored)))
    rng = np.random.default_rng(3)
    uni_bg = rng.random((100, 7))
    uni_states = rng.random((args.uniform_states, 7))
    driving = bag_states()[:: args.driving_every]

    for name, states, bg, w in [
        ("uniform", uni_states, uni_bg, np.ones(100)),
        ("driving", driving, stored, np.asarray(w_stored, dtype=np.float64)),
    ]:
        brute = BruteForce(f, bg, w)
        # shap's Independent masker weights the background uniformly.
        masker = shap.maskers.Independent(bg, max_samples=len(bg))
        ex = shap.ExactExplainer(f, masker)
        if args.check:
            got = ex(states[:3]).values
            want = np.array([brute.explain(x) for x in states[:3]])
            print(f"{name}: max |shap - brute force| = {np.abs(got - want).max():.2e}")
        b_cpu, b_wall = per_state_ms(brute.explain, states, args.repeats)
        s_cpu, s_wall = per_state_ms(lambda x: ex(x[None, :], silent=True), states, args.repeats)
        print(
            f"{name}: {len(states)} states, K = {len(bg)}: numpy brute force "
            f"{b_cpu:.2f} ms/state CPU ({b_wall:.2f} wall); "
            f"shap.ExactExplainer {s_cpu:.2f} ms/state CPU ({s_wall:.2f} wall)"
        )


if __name__ == "__main__":
    main()
