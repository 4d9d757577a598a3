"""The one compiled part: the search's fitness kernel (hybrid_planner/_fastcost.c).

Optional: where no C compiler is found the package installs without it and the numpy kernel
(the reference, cost.py) runs instead; `hybrid_planner.space.kernel.NAME` says which one is in use.
"""

import sys

from setuptools import Extension, setup

# No fused multiply-adds: the kernel then rounds as numpy does, step by step.
FLAGS = ["/O2", "/fp:precise"] if sys.platform == "win32" else ["-O2", "-ffp-contract=off"]

setup(ext_modules=[Extension("hybrid_planner._fastcost", ["hybrid_planner/_fastcost.c"],
                             extra_compile_args=FLAGS, optional=True)])
