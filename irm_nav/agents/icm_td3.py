"""ICM + TD3: TD3 on external reward plus the intrinsic curiosity module's reward."""

from irm_nav.agents.off_policy import OffPolicySpec
from irm_nav.agents.td3 import LearnerSpec

SPEC = OffPolicySpec(LearnerSpec(), use_icm=True)
