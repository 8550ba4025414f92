"""Demonstration generators (seeded, documented) and the demonstration file format.

Each generator is its own module; every one returns :class:`DemoSet` objects
that can be saved and reloaded, so users can bring their own recordings in the
same format.
"""

from .format import DemoSet, load_demos, save_demos

__all__ = ["DemoSet", "load_demos", "save_demos"]
