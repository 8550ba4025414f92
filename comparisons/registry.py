"""The experiments by command-line name (Sec. V of the paper)."""

from __future__ import annotations

from importlib import import_module

from wbc.errors import UnknownNameError

from .experiment import Experiment

#: name → (module, class); the default experiment first.
EXPERIMENTS: dict[str, tuple[str, str]] = {
    "library-adaptation": ("comparisons.experiments.library_adaptation", "LibraryAdaptation"),
    "tracking": ("comparisons.experiments.tracking", "Tracking"),
    "expert": ("comparisons.experiments.expert", "Expert"),
    "data-efficiency": ("comparisons.experiments.data_efficiency", "DataEfficiency"),
    "icub-contacts": ("comparisons.experiments.icub_contacts", "ICubContacts"),
    "robustness": ("comparisons.experiments.robustness", "Robustness"),
    "human-demos": ("comparisons.experiments.human_demos", "HumanDemos"),
}
DEFAULT = "library-adaptation"


def available() -> list[str]:
    """Experiments whose module is present."""
    out = []
    for name, (mod, _) in EXPERIMENTS.items():
        try:
            import_module(mod)
        except ModuleNotFoundError as e:
            if e.name != mod:
                raise
            continue
        out.append(name)
    return out


def get(name: str) -> Experiment:
    if name not in EXPERIMENTS or name not in available():
        raise UnknownNameError("experiment", name, available())
    mod, cls = EXPERIMENTS[name]
    return getattr(import_module(mod), cls)()
