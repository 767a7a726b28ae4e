"""DDPG (Lillicrap et al. 2016): one critic, no target smoothing, actor updated every step."""

from irm_nav.agents.off_policy import OffPolicySpec
from irm_nav.agents.td3 import LearnerSpec

SPEC = OffPolicySpec(LearnerSpec(heads=1, policy_delay=1, target_smoothing=False))
