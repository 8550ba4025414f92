"""The compiled part of the package; everything else is in pyproject.toml.

Three C modules over the buffer protocol (they need only a C compiler and the Python headers):
``wbc._cascade``, the Bayesian cascade of Eq. 7–9; ``wbc._limits``, the joint limits on q̈ and the
feasibility tests of every step; ``wbc._plan``, the plan's per-step arithmetic.  All three are optional:
where they do not build, the install goes on and ``wbc`` uses the numpy implementations (``wbc.kernels``
says which are in use).  ``-ffp-contract=off``: no ``a * b + c`` fused into one rounding (GCC's default on
targets with FMA, such as aarch64), and on 32-bit x86 ``-msse2 -mfpmath=sse`` (no 80-bit intermediates),
so that ``wbc._limits`` and ``wbc._plan`` give numpy's numbers bit for bit.
"""

import platform
import sys

from setuptools import Extension, setup

FLAGS = [] if sys.platform == "win32" else ["-ffp-contract=off"]  # MSVC does not contract by default
if FLAGS and platform.machine().lower() in ("i386", "i486", "i586", "i686", "x86"):
    FLAGS += ["-msse2", "-mfpmath=sse"]  # 32-bit x86: doubles in SSE registers, not x87's 80-bit ones

setup(ext_modules=[Extension(f"wbc.{name}", [f"wbc/{name}.c"], depends=["wbc/_buffers.h"], extra_compile_args=FLAGS,
                             optional=True) for name in ("_cascade", "_limits", "_plan")])
