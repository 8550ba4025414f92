"""The task library: each task turns robot state and time into a prior or soft constraints.

* priors: :class:`JointProMPPrior`, :class:`PosturePrior`
* constraints: :class:`FrameProMPTask`, :class:`CoMProMPTask`, :class:`ExpertPDTask`,
  :class:`CoMPDTask`, :class:`PostureTask`, :class:`FunctionTask`
* limits for the QP backends: :class:`JointLimits`
"""

from .base import AXES, ConstraintTask, FrameCoordinates, PriorTask, Task, policy_distribution
from .expert import CoMPDTask, ExpertPDTask, FunctionTask
from .limits import JointLimits
from .posture import PosturePrior, PostureTask
from .promp_tasks import CoMProMPTask, FrameProMPTask, JointProMPPrior

__all__ = [
    "AXES", "CoMPDTask", "CoMProMPTask", "ConstraintTask", "ExpertPDTask", "FrameCoordinates",
    "FrameProMPTask", "FunctionTask", "JointLimits", "JointProMPPrior", "PosturePrior", "PostureTask",
    "PriorTask", "Task", "policy_distribution",
]
