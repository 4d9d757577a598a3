"""Which fitness kernel the searches use.

`compiled` is the C kernel (`_fastcost.c`, built at install where a C compiler is found);
`numpy` is `CostModel.evaluate_xy`, the reference the C kernel is tested against. They agree to
rounding (about 1e-15 relative), not bit for bit, so a seed reproduces a run exactly on the same
kernel; `NAME` is recorded in every result. `HYBRID_PLANNER_KERNEL=numpy` forces the reference.
"""

from __future__ import annotations

import os

try:
    from . import _fastcost as compiled
except ImportError:  # installed without a C compiler
    compiled = None

if os.environ.get("HYBRID_PLANNER_KERNEL", "").strip().lower() == "numpy":
    compiled = None

NAME = "compiled" if compiled is not None else "numpy"
