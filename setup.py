"""The one compiled part: the search's fitness kernel (hybrid_planner/_fastcost.c).

Optional: where no C compiler is found the package installs without it and the numpy kernel
(the reference, cost.py) runs instead; `hybrid_planner.kernel.NAME` says which one is in use.
"""

from setuptools import Extension, setup

setup(ext_modules=[Extension("hybrid_planner._fastcost", ["hybrid_planner/_fastcost.c"],
                             extra_compile_args=["-O2"], optional=True)])
