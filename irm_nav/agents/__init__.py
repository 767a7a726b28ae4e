"""Agents by name: `make_agent(name, config, env, axis_name=None)`.

Every agent has `init(key, hyper) -> state`, `iteration(state) -> (state, metrics)` (one
vectorised environment step, or `a3c_n_steps` of them, plus its gradient updates) and
`policy(state) -> (obs -> action)`, the deterministic policy used for evaluation, and
`device_local(state)`: which leaves of a state each device holds its own of in
data-parallel training (True; the rest are the same on every device). `axis_name` names
the mesh axis of that training (`irm_nav.distributed`); None builds the one-device agent.
"""

from __future__ import annotations

from irm_nav.agents import a3c, ddpg, icm_td3, irm_td3
from irm_nav.agents.off_policy import OffPolicyAgent, OffPolicySpec
from irm_nav.agents.td3 import LearnerSpec

ALGORITHMS = {
    "ddpg": ddpg.SPEC,
    "td3": OffPolicySpec(LearnerSpec()),
    "icm_td3": icm_td3.SPEC,
    "irm_td3": irm_td3.SPEC,
    "a3c": a3c.A3CSpec(),
}


def make_agent(name: str, config, env, axis_name: str | None = None):
    spec = ALGORITHMS[name]
    if isinstance(spec, a3c.A3CSpec):
        return a3c.A3CAgent(spec, config, env, axis_name)
    if config.policy_delay is not None:  # else the algorithm's own: 2 for the TD3 family, 1 for DDPG
        spec = spec._replace(learner=spec.learner._replace(policy_delay=config.policy_delay))
    return OffPolicyAgent(spec, config, env, axis_name)
