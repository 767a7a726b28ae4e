"""The exported policy in numpy alone (policy.npz from python -m experiments.export).

    policy = Runner("policy.npz")
    action, command, state = policy(raw_observation)   # (..., obs) in m and rad -> (..., 2), (..., 2) in m/s and rad/s

The input is the raw observation of card.json (metres and radians); the file's `obs_scale`
does training's normalisation. `state` is the recurrent state: None for these feed-forward
actors, passed in and returned so that a caller is ready for a recurrent one."""

import numpy as np


class Runner:
    def __init__(self, path):
        with np.load(path) as f:
            self.scale = f["obs_scale"]
            self.layers = [(f[f"kernel_{i}"], f[f"bias_{i}"]) for i in range(int(f["layers"]))]
            self.action_size = int(f["action_size"])
            self.command_scale, self.command_offset = f["command_scale"], f["command_offset"]

    def __call__(self, observation, state=None):
        x = np.asarray(observation, np.float32) / self.scale
        for i, (kernel, bias) in enumerate(self.layers):
            x = x @ kernel + bias
            if i < len(self.layers) - 1:
                x = np.maximum(x, 0.0)
        action = np.tanh(x[..., : self.action_size])  # a Gaussian head's outputs hold the mean first
        return action, action * self.command_scale + self.command_offset, state
