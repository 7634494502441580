"""Makes the committed ONNX test actors with PyTorch (run by hand; CI does not need torch):

    python3 -m venv /tmp/torchvenv && /tmp/torchvenv/bin/pip install torch onnx numpy
    /tmp/torchvenv/bin/python tests/data/onnx/make_torch_models.py

* `torch_cleanrl_actor.onnx`: CleanRL's DDPG/TD3 actor (`fc1`, `fc2`, `fc_mu`, then
  `tanh(..) * action_scale + action_bias` with the scale and bias as registered buffers),
  64 units, taking the min-max normalized state.
* `sb3_td3_actor.onnx`: Stable-Baselines3's TD3 actor as its ONNX export guide wraps it
  (`features_extractor` = Flatten, `mu` = Sequential(Linear, ReLU, Linear, ReLU, Linear,
  Tanh)), 2 × 32 units, exported with a dynamic batch axis, taking raw states (the metadata
  says `input_normalized = false`; the graph normalizes itself with Sub/Div of constants).

Weights are seeded (torch.manual_seed); `*.reference.json` holds states and torch's own
actions for them, so the tests compare onnxruntime and rlshap with the exporting framework.
"""

import json
import pathlib

import numpy as np
import torch
from torch import nn

OUT = pathlib.Path(__file__).resolve().parent
FEATURES = ["velocity", "prev_acceleration", "current_speed_limit", "future_speed_limit_1",
            "future_speed_limit_2", "future_distance_1", "future_distance_2"]
UNITS = ["m/s", "m/s^2", "m/s", "m/s", "m/s", "m", "m"]
LO = [0.0, -3.0, 0.0, 0.0, 0.0, 0.0, 0.0]
HI = [37.0, 3.0, 37.0, 37.0, 37.0, 150.0, 150.0]


class CleanRLActor(nn.Module):
    def __init__(self):
        super().__init__()
        self.fc1 = nn.Linear(7, 64)
        self.fc2 = nn.Linear(64, 64)
        self.fc_mu = nn.Linear(64, 1)
        # action space [-1, 1] scaled as CleanRL does for any Box; 0.9/0.05 keeps it inside.
        self.register_buffer("action_scale", torch.tensor([0.9], dtype=torch.float32))
        self.register_buffer("action_bias", torch.tensor([0.05], dtype=torch.float32))

    def forward(self, x):
        x = torch.relu(self.fc1(x))
        x = torch.relu(self.fc2(x))
        x = torch.tanh(self.fc_mu(x))
        return x * self.action_scale + self.action_bias


class SB3Actor(nn.Module):
    """SB3's TD3 Actor: features_extractor (Flatten) then mu; normalization in front."""

    def __init__(self):
        super().__init__()
        self.register_buffer("lo", torch.tensor(LO, dtype=torch.float32))
        self.register_buffer("span", torch.tensor(np.subtract(HI, LO), dtype=torch.float32))
        self.features_extractor = nn.Flatten()
        self.mu = nn.Sequential(nn.Linear(7, 32), nn.ReLU(), nn.Linear(32, 32), nn.ReLU(),
                                nn.Linear(32, 1), nn.Tanh())

    def forward(self, obs):
        return self.mu(self.features_extractor((obs - self.lo) / self.span))


def export(module, name, normalized):
    module.eval()
    path = OUT / f"{name}.onnx"
    dummy = torch.zeros(1, 7)
    torch.onnx.export(module, dummy, str(path), input_names=["obs"], output_names=["action"],
                      dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}},
                      opset_version=17, dynamo=False)
    import onnx
    m = onnx.load(str(path))
    onnx.helper.set_model_props(m, {
        "rlshap.feature_names": json.dumps(FEATURES),
        "rlshap.feature_units": json.dumps(UNITS),
        "rlshap.input_min": json.dumps(LO),
        "rlshap.input_max": json.dumps(HI),
        "rlshap.input_normalized": "true" if normalized else "false",
    })
    onnx.save(m, str(path))
    rng = np.random.default_rng(17)
    raw = np.array(LO) + rng.uniform(0.0, 1.0, (16, 7)) * (np.array(HI) - np.array(LO))
    x = (raw - np.array(LO)) / (np.array(HI) - np.array(LO)) if normalized else raw
    with torch.no_grad():
        y = module(torch.tensor(x, dtype=torch.float32)).numpy()[:, 0]
    (OUT / f"{name}.reference.json").write_text(json.dumps({
        "states_raw": raw.tolist(), "input_normalized": normalized,
        "torch_actions": [float(v) for v in y], "torch_version": torch.__version__,
    }, indent=1) + "\n")
    print(f"wrote {path} ({path.stat().st_size} bytes)")


if __name__ == "__main__":
    torch.manual_seed(1)
    export(CleanRLActor(), "torch_cleanrl_actor", True)
    torch.manual_seed(2)
    export(SB3Actor(), "sb3_td3_actor", False)
