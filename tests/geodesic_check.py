"""An independent check on WGS84 (geographiclib only: no code shared with the local frame):
the smallest ground distance from the flown legs (geodesics between the exported waypoints) to
each zone of a QGroundControl .plan geofence."""

import numpy as np
import shapely
from geographiclib.geodesic import Geodesic

G = Geodesic.WGS84


def _leg_samples(lat0, lon0, lat1, lon1, step_m):
    line = G.InverseLine(lat0, lon0, lat1, lon1)
    k = max(2, int(np.ceil(line.s13 / step_m)) + 1)
    for s in np.linspace(0.0, line.s13, k):
        g = line.Position(s)
        yield g["lat2"], g["lon2"]


def flown_points(plan: dict, step_m: float = 200.0) -> list[tuple[float, float]]:
    m = plan["mission"]
    # Items that fly to a position; those that act where the vehicle is (a takeoff, a camera
    # trigger: 0, 0 or null) add no leg.
    pts = [tuple(m["plannedHomePosition"][:2])] + [
        (it["params"][4], it["params"][5]) for it in m["items"]
        if it["params"][4] not in (None, 0) or it["params"][5] not in (None, 0)]
    out = []
    for (a, b), (c, d) in zip(pts, pts[1:]):
        out += list(_leg_samples(a, b, c, d, step_m))
    return out


def _edge_samples(polygon, step_m):
    ring = list(polygon) + [polygon[0]]
    out = []
    for (a, b), (c, d) in zip(ring, ring[1:]):
        out += list(_leg_samples(a, b, c, d, step_m))
    return out


def clearances(plan: dict, step_m: float = 200.0, edge_step_m: float = 25.0) -> list[float]:
    """Per zone of the plan's geoFence: the smallest ground clearance (m) of the flown track,
    negative when it enters an exclusion zone or leaves a fence."""
    pts = flown_points(plan, step_m)
    fence = plan["geoFence"]
    out = []
    for z in fence["circles"]:
        (clat, clon), r = z["circle"]["center"], z["circle"]["radius"]
        d = np.array([G.Inverse(clat, clon, a, b, Geodesic.DISTANCE)["s12"] for a, b in pts])
        out.append(float((r - d).min() if z["inclusion"] else (d - r).min()))
    for z in fence["polygons"]:
        edge = _edge_samples(z["polygon"], edge_step_m)
        shape = shapely.Polygon([(b, a) for a, b in z["polygon"]])  # inside test only
        worst = np.inf
        for a, b in pts:
            # nearest edge sample: a coarse pre-pick in degrees, then geodesic distances
            e = np.array(edge)
            near = np.argsort((e[:, 0] - a) ** 2 + ((e[:, 1] - b) * np.cos(np.radians(a))) ** 2)[:8]
            d = min(G.Inverse(a, b, *e[k], Geodesic.DISTANCE)["s12"] for k in near)
            inside = shape.contains(shapely.Point(b, a))
            wrong = (not inside) if z["inclusion"] else inside
            worst = min(worst, -d if wrong else d)
        out.append(float(worst))
    return out
