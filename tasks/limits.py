"""The robot's joint limits as limits on q̈: :class:`wbc.joint_limits.JointLimits`, re-exported.

The formulas live in :mod:`wbc.joint_limits` (the controller turns them on by
default); ``tasks.JointLimits`` is the same class.
"""

from wbc.joint_limits import JointLimits

__all__ = ["JointLimits"]
