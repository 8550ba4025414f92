"""ProMPs (Sec. III-A, III-D; Eq. 1–3, 10–12): learning, conditioning, the
discrete-time stochastic feedback controller and robust tracking.

Knows nothing of robots: a ProMP is a distribution over trajectories of some
``d``-dimensional coordinates (joints or an end effector alike).
"""

from .basis import GaussianBasis
from .controller import GainReport, ProMPController, Stabilisation, discrete_plant
from .io import ProMPLibrary, load_library, load_promp, save_library, save_promp
from .mixture import ProMPMixture
from .promp import PriorWarning, ProMP, ViaPoint
from .robust import RobustController
from .selection import Selection, cross_validate, log_likelihood

__all__ = ["GaussianBasis", "GainReport", "PriorWarning", "ProMP", "ProMPController", "ProMPLibrary", "ProMPMixture",
           "RobustController", "Selection", "Stabilisation", "ViaPoint", "discrete_plant", "load_library", "load_promp",
           "save_library", "save_promp", "cross_validate", "log_likelihood"]
