"""The compiled part of the package; everything else is in pyproject.toml.

``wbc._cascade`` is the Bayesian cascade of Eq. 7–9 in C (plain C over the
buffer protocol: it needs only a C compiler and the Python headers).  It is
optional: where it does not build, the install goes on and ``wbc`` uses the
numpy implementation (``wbc.solvers.bayes.KERNEL`` says which is in use).
"""

from setuptools import Extension, setup

setup(ext_modules=[Extension("wbc._cascade", ["wbc/_cascade.c"], optional=True)])
