"""A planned 3-D track scored and re-profiled on the SPSO benchmark's own cost.

With the horizontal track fixed, MyCost's altitude terms are convex in the node altitudes:
5 sum_i |(dx_i, dy_i, dz_i)| (pixels and metres, as MyCost mixes them) is a sum of norms and
10 sum |z_i - H(node) - 150| an l1 norm; J2 does not depend on z. MyCost's J4 climb term
(changes over 45 deg of its climb angle, metres over pixels) is not in this convex problem: the
track's MyCost counts it, whatever it is (0 in every measured run). `mycost_profile` minimises
the rest exactly under the scenario's band for every point of every segment
(refine/profile.py), so the track stays what the audit passes.
"""

from __future__ import annotations

import numpy as np

from ...refine.profile import LegsAndTarget, lift
from .cost import B1, B3
from .frame import local_to_pixels, track_cost


def mycost_profile(model, scenario, terrain, nodes: np.ndarray, origin):
    """(profile, MyCost): the track's altitudes re-chosen for MyCost within the exact band."""
    x, y = local_to_pixels(nodes, origin)
    ground = model.ground(x, y)
    dxy = np.hypot(np.diff(x), np.diff(y))
    mid = (model.zmax + model.zmin) / 2

    # MyCost sees S and T at its own ends (H(round) + 150): only the free nodes' z count in J3,
    # and J1's first and last legs run to its ends.
    objective = LegsAndTarget(flat=dxy, ends=(float(ground[0] + model.start[2]),
                                              float(ground[-1] + model.end[2])),
                              target=ground[1:-1] + mid, w_legs=B1, w_target=B3)
    prof = lift(scenario, terrain, nodes, objective=objective)
    return prof, track_cost(model, prof.nodes, origin)
