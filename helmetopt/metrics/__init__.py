"""Injury metrics of head kinematics, concussion risk functions and signal filters.

Every vector input (linear acceleration, angular velocity, angular acceleration) is in
the SAE J211 head frame: origin at the head CG, x forward, y right, z down.
"""

from .brain import (
    BRIC_CRITICAL_ANGULAR_VELOCITY_RAD_S,
    DamageModel,
    brain_injury_criterion,
    bric_risk,
    coupled_stiffness_matrix,
    damage,
)
from .filters import LowPassBiquad, butterworth_lowpass, cfc_filter
from .kinematics import (
    angular_acceleration,
    head_injury_criteria,
    head_injury_criterion,
    hic15,
    hic36,
    peak_resultant,
    resultant,
    severity_index,
    smooth_head_injury_criterion,
)
from .risk import (
    RISK_FUNCTIONS,
    AbstractRisk,
    BricWeibullRisk,
    ExpectedConcussions,
    LogisticRisk,
    combined_metric,
    expected_concussions,
)
from .sampling import uniform_sample_interval_s
from .strain import KTHStrainNetwork, StrainEstimate, csdm15, mps95, strain_features
