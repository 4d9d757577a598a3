"""The waypoint table a mission planner reads: position, leg, bearing, turn, distance to go,
ETA at the vehicle's cruise speed (report table and waypoints.csv alike)."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass

import numpy as np

from ..earth.frame import Origin, to_geodetic
from ..earth.terrain import terrain_of
from ..earth.terrain.los import DEFAULT_K, ceiling, radars_of, slant_km
from ..space import nodes as layout

COLUMNS = ("wp", "lat_deg", "lon_deg", "x_km", "y_km", "leg_km", "bearing_deg", "turn_deg",
           "to_go_km", "eta_s")
#: 3-D tracks add these: altitude AMSL and above the terrain, and the leg's climb angle.
ALTITUDE_COLUMNS = ("amsl_m", "agl_m", "climb_deg")
#: ... and with line-of-sight radars, how far under the lowest masking ceiling the waypoint is.
HIDDEN_COLUMN = "hidden_margin_m"


@dataclass(frozen=True)
class Waypoint:
    name: str
    lat: float | None
    lon: float | None
    x: float
    y: float
    leg: float
    """Length of the leg that ends here, km (0 at S)."""
    bearing: float | None
    """Initial true bearing of the leg that leaves here, degrees from north (None at T); a grid
    bearing in the local frame when the scenario has no geographic origin."""
    turn: float
    """Signed turn here, degrees: positive to the left (counter-clockwise), 0 at S and T."""
    to_go: float
    """Distance left to T along the track, km."""
    eta: float | None
    """Seconds from S at the cruise speed (None without a speed)."""
    amsl: float | None = None
    """3-D: altitude, m above mean sea level."""
    agl: float | None = None
    """3-D: height above the terrain under the waypoint, m."""
    climb: float | None = None
    """3-D: flight-path angle of the leg that leaves here, degrees (None at T)."""
    hidden: float | None = None
    """With line-of-sight radars: the lowest masking ceiling above the waypoint less its
    altitude, m (negative: a radar sees it; inf: hidden at any height; nan: no radar within
    slant range); None without them."""


def waypoints(scenario, nodes: np.ndarray, first: int = 0) -> list[Waypoint]:
    """The waypoint table of a track; `first` > 0 (a re-plan from node K of an earlier track)
    numbers them on from there, the UAV's position being WP K."""
    nodes, heights = layout.split(nodes)
    d = np.diff(nodes, axis=0)
    legs = np.hypot(d[:, 0], d[:, 1])
    if heights is not None:  # 3-D: legs and distances flown are 3-D lengths
        legs = np.sqrt(legs ** 2 + (np.diff(heights) / 1000.0) ** 2)

        ground = terrain_of(scenario).height(nodes)
        climbs = np.degrees(np.arctan2(np.diff(heights), np.hypot(d[:, 0], d[:, 1]) * 1000.0))
    total = float(legs.sum())
    done = np.concatenate([[0.0], np.cumsum(legs)])
    lat = lon = None
    if scenario.geo is not None:
        from pyproj import Geod

        lat, lon = to_geodetic(nodes, Origin(*scenario.geo.origin))
        az, _, _ = Geod(ellps="WGS84").inv(lon[:-1], lat[:-1], lon[1:], lat[1:])
        bearings = np.mod(az, 360.0)
    else:
        bearings = np.mod(np.degrees(np.arctan2(d[:, 0], d[:, 1])), 360.0)
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    dot = (d[:-1] * d[1:]).sum(axis=1)
    turns = np.concatenate([[0.0], np.degrees(np.arctan2(cross, dot)), [0.0]])
    turns[np.abs(turns) < 5e-4] = 0.0  # no "-0.000" for straight-through nodes
    speed = scenario.vehicle.cruise_speed
    hidden = _hidden_margins(scenario, nodes, heights)
    out = []
    for i in range(len(nodes)):
        name = "T" if i == len(nodes) - 1 else ("S" if first == 0 else f"WP{first} (UAV)") \
            if i == 0 else f"WP{first + i}"
        out.append(Waypoint(name, None if lat is None else float(lat[i]),
                            None if lon is None else float(lon[i]), float(nodes[i, 0]),
                            float(nodes[i, 1]), float(legs[i - 1]) if i else 0.0,
                            float(bearings[i]) if i < len(nodes) - 1 else None, float(turns[i]),
                            total - float(done[i]),
                            None if speed is None else float(done[i]) * 1000.0 / speed,
                            *((None, None, None) if heights is None else
                              (float(heights[i]), float(heights[i] - ground[i]),
                               float(climbs[i]) if i < len(nodes) - 1 else None)),
                            None if hidden is None else float(hidden[i])))
    return out


def _hidden_margins(scenario, xy: np.ndarray, heights) -> np.ndarray | None:
    """Per waypoint, the exact masking ceiling of the nearest-to-seeing LOS radar less the
    altitude (m): the margin the audit's proof has there."""
    if heights is None or not scenario.sight_radars:
        return None

    terrain = terrain_of(scenario)
    k = scenario.terrain.refraction_k or DEFAULT_K
    out = np.full(len(xy), np.nan)
    for radar in radars_of(scenario, terrain):
        for i, (p, z) in enumerate(zip(xy, heights)):
            if slant_km(radar, p, z) <= radar.range_km:
                m = float(ceiling(terrain, radar, p[None], k, scenario.constraints.los_margin_m)[0])
                out[i] = m - z if np.isnan(out[i]) else min(out[i], m - z)
    return out


def clock(seconds: float | None) -> str:
    if seconds is None:
        return "–"
    s = int(round(seconds))
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


def turn_text(turn: float) -> str:
    if abs(turn) < 0.05:
        return "0.0"
    return f"{'L' if turn > 0 else 'R'} {abs(turn):.1f}"


def table_rows(wps: list[Waypoint]) -> list[list[str]]:
    def deg(v: float | None) -> str:
        return "–" if v is None else f"{v:.6f}"

    rows = [[w.name, deg(w.lat), deg(w.lon), f"{w.x:.3f}", f"{w.y:.3f}",
             f"{w.leg:.3f}" if w.leg else "–",
             "–" if w.bearing is None else f"{w.bearing:05.1f}", turn_text(w.turn),
             f"{w.to_go:.3f}", clock(w.eta)] for w in wps]
    if wps and wps[0].amsl is not None:
        for row, w in zip(rows, wps):
            row += [f"{w.amsl:.1f}", f"{w.agl:.1f}", "–" if w.climb is None else f"{w.climb:+.2f}"]
    if wps and wps[0].hidden is not None:
        for row, w in zip(rows, wps):
            row.append("out of range" if math.isnan(w.hidden) else
                       "hidden at any height" if w.hidden == math.inf else f"{w.hidden:.1f}")
    return rows


def csv_text(wps: list[Waypoint]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    three_d = bool(wps) and wps[0].amsl is not None
    hidden = bool(wps) and wps[0].hidden is not None
    w.writerow(COLUMNS + (ALTITUDE_COLUMNS if three_d else ()) + ((HIDDEN_COLUMN,) if hidden else ()))
    for p in wps:
        row = [p.name, "" if p.lat is None else f"{p.lat:.9f}",
               "" if p.lon is None else f"{p.lon:.9f}", f"{p.x:.6f}", f"{p.y:.6f}",
               f"{p.leg:.6f}", "" if p.bearing is None else f"{p.bearing:.3f}",
               f"{p.turn:.3f}", f"{p.to_go:.6f}", "" if p.eta is None else f"{p.eta:.1f}"]
        if three_d:
            row += [f"{p.amsl:.3f}", f"{p.agl:.3f}", "" if p.climb is None else f"{p.climb:.3f}"]
        if hidden:  # empty where no radar reaches the waypoint, inf where hidden at any height
            row.append("" if math.isnan(p.hidden) else f"{p.hidden:.3f}")
        w.writerow(row)
    return buf.getvalue()


def flight_time(scenario, length_km: float) -> str | None:
    speed = scenario.vehicle.cruise_speed
    if speed is None or not math.isfinite(length_km):
        return None
    return clock(length_km * 1000.0 / speed)
