"""IRM + TD3 (the paper's method): TD3 on external reward plus the intrinsic reward
mechanism, the combination of ICM and REM signals defined in intrinsic.py."""

from irm_nav.agents.off_policy import OffPolicySpec
from irm_nav.agents.td3 import LearnerSpec

SPEC = OffPolicySpec(LearnerSpec(), use_icm=True, use_rem=True)
