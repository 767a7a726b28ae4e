"""The exported policy in numpy alone (policy.npz from python -m experiments.export).

    policy = Runner("policy.npz")
    action, command, state = policy(raw_observation)          # an episode's first step
    action, command, state = policy(raw_observation, state)   # every later one

observation (..., obs) in m and rad -> action (..., 2), command (..., 2) in m/s and rad/s;
the file's `obs_scale` does training's normalisation. `state` (card.json's actor.state) is
None without a memory, else a dict of (..., size) arrays: `reset_state`'s when None."""

import numpy as np

GRU_WEIGHTS = ("ir_kernel", "ir_bias", "iz_kernel", "iz_bias", "in_kernel", "in_bias", "hr_kernel", "hz_kernel", "hn_kernel", "hn_bias")


def reset_state(sizes, observation):
    """An episode's first state for tensors {name: size}: `frames` (a history) holds the first
    observation repeated to its size; every other tensor is zeros."""
    obs = np.asarray(observation, np.float32)
    return {n: np.tile(obs, s // obs.shape[-1]) if n == "frames" else np.zeros((*obs.shape[:-1], s), np.float32) for n, s in sizes.items()}


class Runner:
    def __init__(self, path):
        with np.load(path) as f:
            self.scale, self.action_size = f["obs_scale"], int(f["action_size"])
            self.layers = [(f[f"kernel_{i}"], f[f"bias_{i}"]) for i in range(int(f["layers"]))]
            self.command_scale, self.command_offset = f["command_scale"], f["command_offset"]
            self.memory, self.k = str(f["memory"]), int(f["history"])
            self.gru = {n: f[f"gru_{n}"] for n in GRU_WEIGHTS} if self.memory == "gru" else None
        self.sizes = {"history": {"frames": self.scale.shape[0] * (self.k - 1)},
                      "gru": {"h": self.layers[0][0].shape[0] - self.scale.shape[0], "prev_action": self.action_size}}.get(self.memory, {})

    def gru_step(self, h, x):  # flax's GRUCell
        g, sigmoid = self.gru, lambda v: 1.0 / (1.0 + np.exp(-v))
        r = sigmoid(x @ g["ir_kernel"] + g["ir_bias"] + h @ g["hr_kernel"])
        z = sigmoid(x @ g["iz_kernel"] + g["iz_bias"] + h @ g["hz_kernel"])
        n = np.tanh(x @ g["in_kernel"] + g["in_bias"] + r * (h @ g["hn_kernel"] + g["hn_bias"]))
        return (1.0 - z) * n + z * h

    def __call__(self, observation, state=None):
        obs = np.asarray(observation, np.float32)
        state = reset_state(self.sizes, obs) if self.sizes and state is None else state
        x = obs / self.scale
        if self.memory == "history":  # the MLP reads the previous k - 1 observations and this one, oldest first
            stack = np.concatenate([state["frames"], obs], axis=-1)
            x, state = stack / np.tile(self.scale, self.k), {"frames": stack[..., obs.shape[-1] :]}
        elif self.memory == "gru":  # the core reads (observation, previous action), the MLP (new hidden state, observation)
            h = self.gru_step(state["h"], np.concatenate([x, state["prev_action"]], axis=-1))
            x = np.concatenate([h, x], axis=-1)
        for i, (kernel, bias) in enumerate(self.layers):
            x = x @ kernel + bias
            x = np.maximum(x, 0.0) if i < len(self.layers) - 1 else x
        action = np.tanh(x[..., : self.action_size])  # a Gaussian head's outputs hold the mean first
        state = {"h": h, "prev_action": action} if self.memory == "gru" else state
        return action, action * self.command_scale + self.command_offset, state
