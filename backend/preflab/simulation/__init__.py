"""The paper's RQ1 experiment: simulated users teaching a linear reward.

Imports only :mod:`preflab.algorithms` (and matplotlib, lazily, for plots).
"""

from .experiment import ExperimentConfig, UserRun, run_experiment, run_user
from .metrics import alignment, auc, quality, regret
from .users import SimulatedUser

__all__ = [
    "ExperimentConfig",
    "SimulatedUser",
    "UserRun",
    "alignment",
    "auc",
    "quality",
    "regret",
    "run_experiment",
    "run_user",
]
