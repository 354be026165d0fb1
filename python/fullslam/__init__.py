"""fullslam: graph SLAM (Ceres + CHOLMOD) from Python.

The compiled extension ``fullslam._fullslam`` holds every class and function;
this package re-exports them, so ``import fullslam`` is all a script needs::

    g = fullslam.read_graph("intel.g2o")
    fullslam.initialize(g)                      # what `fullslam optimize` does first
    s = fullslam.Optimizer(max_iterations=100).optimize(g)
    print(s.final_chi2)

docs/python.md describes the module: the GIL and Ctrl-C, errors, custom
factors written in Python and their speed.
"""

from . import _fullslam
from ._fullslam import *  # noqa: F401,F403  (the extension is the API)

__all__ = [name for name in dir(_fullslam) if not name.startswith("_")]
__doc__ = __doc__
