"""The task library: each task turns robot state and time into a prior or soft constraints.

* priors: :class:`JointProMPPrior`, :class:`PosturePrior`
* constraints over coordinates (:class:`FrameCoordinates`, :class:`FrameOrientationCoordinates`,
  :class:`FramePoseCoordinates`, :class:`FrameRotationVectorCoordinates`, :class:`FrameGazeCoordinates`,
  :class:`CoMCoordinates`, ...):
  :class:`PDTask` (:class:`ExpertPDTask`, :class:`CoMPDTask`) and :class:`ProMPTask`
  (:class:`FrameProMPTask`, :class:`CoMProMPTask`); :class:`PostureTask`, :class:`FunctionTask`
* limits for the QP backends: :class:`JointLimits`

A learned controller enters through the :class:`Policy` protocol.
"""

from .base import ConstraintTask, PriorTask, Task
from .coordinates import (
    AXES,
    CoMCoordinates,
    Coordinates,
    FrameAxisCoordinates,
    FrameCoordinates,
    FrameGazeCoordinates,
    FrameOrientationCoordinates,
    FramePoseCoordinates,
    FrameRotationVectorCoordinates,
    StackedCoordinates,
)
from .expert import CoMPDTask, ExpertPDTask, FunctionTask, PDTask
from .limits import JointLimits
from .policy import Policy
from .posture import PosturePrior, PostureTask
from .promp_tasks import CoMProMPTask, FrameProMPTask, JointProMPPrior, ProMPTask

__all__ = [
    "AXES", "CoMCoordinates", "CoMPDTask", "CoMProMPTask", "ConstraintTask", "Coordinates", "ExpertPDTask",
    "FrameAxisCoordinates", "FrameCoordinates", "FrameGazeCoordinates", "FrameOrientationCoordinates",
    "FramePoseCoordinates", "FrameRotationVectorCoordinates", "FrameProMPTask", "FunctionTask", "JointLimits", "JointProMPPrior", "PDTask", "Policy",
    "PosturePrior", "PostureTask", "PriorTask", "ProMPTask", "StackedCoordinates", "Task",
]
