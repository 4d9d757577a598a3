"""The C kernel (`_fastcost.c`, built at install where a C compiler is found), or None: built
without one, or `HYBRID_PLANNER_KERNEL=numpy`, which forces the NumPy references everywhere
(space/kernel.py says how the two agree)."""

from __future__ import annotations

import os

try:
    from . import _fastcost as kernel
except ImportError:  # installed without a C compiler
    kernel = None

if os.environ.get("HYBRID_PLANNER_KERNEL", "").strip().lower() == "numpy":
    kernel = None
