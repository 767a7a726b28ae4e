"""Agents by name: `make_agent(config, env, axis_name=None)` builds `config.algo`'s.

Every agent has `init(key, hyper) -> state`, `iteration(state) -> (state, metrics)` (one
vectorised environment step, or `a3c.n_steps` of them, plus its gradient updates),
`policy(state) -> (obs -> action)`, the deterministic policy used for evaluation,
`params(state)` (the trained parameters by module), `updates(state)` (gradient steps so
far), `env_steps_per_iteration`, and
`per_device(state)`: which leaves of a state each device holds its own of in data-parallel
training (True; the rest are the same on every device). `axis_name` names the mesh axis of
that training (`irm_nav.training.distributed`); None builds the one-device agent.

The four off-policy algorithms are one agent (`off_policy.py`, the learner in `td3.py`) with
different specs: DDPG is one critic, no target smoothing, the actor updated every step
(Lillicrap et al. 2016); TD3 twin critics, smoothing, the actor and targets every second
critic update (Fujimoto et al. 2018); ICM+TD3 and IRM+TD3 add ICM, and ICM and REM.
"""

from __future__ import annotations

from irm_nav.agents.a3c import A3CAgent, A3CSpec
from irm_nav.agents.off_policy import OffPolicyAgent, OffPolicySpec
from irm_nav.agents.td3 import LearnerSpec

ALGORITHMS = {
    "ddpg": OffPolicySpec(LearnerSpec(heads=1, policy_delay=1, target_smoothing=False)),
    "td3": OffPolicySpec(LearnerSpec()),
    "icm_td3": OffPolicySpec(LearnerSpec(), use_icm=True),
    "irm_td3": OffPolicySpec(LearnerSpec(), use_icm=True, use_rem=True),  # the paper's method
    "a3c": A3CSpec(),
}


def make_agent(config, env, axis_name: str | None = None):
    """The agent of `config.algo` (an `irm_nav.training.config.TrainConfig`) in `env`."""
    spec = ALGORITHMS[config.algo]
    if isinstance(spec, A3CSpec):
        return A3CAgent(spec, config, env, axis_name)
    return OffPolicyAgent(spec, config, env, axis_name)
