"""Exposure when no hidden track exists (issue 28, SPEC §8): a line-of-sight radar adds its
f_j over the seen parts to J (checked against the formula by hand), the profile flies the
ground no height hides without holding the ceiling there, and with max_seen_km > 0 the
viewsheds get a gate along the least-exposed way. The scene: a flat plain 4 km wide whose
every crossing a radar of 3 km sees (as a disc it closes every way)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import hybrid_planner as hp
from dem_reference import SourceSurface
from hybrid_planner.space.altitude import los_exposure
from hybrid_planner.earth.terrain import terrain_of
from hybrid_planner.earth.terrain.los import DEFAULT_K, EARTH_RADIUS_KM

ORIGIN = (46.5, 7.5)


def _strip(tmp_path, max_seen_km: float):
    import rasterio
    from rasterio.transform import from_origin

    step = 1 / 1200
    with rasterio.open(tmp_path / "flat.tif", "w", driver="GTiff", height=400, width=400,
                       count=1, dtype="float32", crs="EPSG:4326",
                       transform=from_origin(7.33, 46.67, step, step)) as dst:
        dst.write(np.full((400, 400), 500.0, "float32"), 1)
    path = tmp_path / f"strip{max_seen_km:g}.toml"
    path.write_text(f'''name = "strip"
start = [-9.0, 0.0]
goal = [9.0, 0.0]
bounds = [[-10.0, -2.0], [10.0, 2.0]]

[[threats]]
name = "Radar"
kind = "radar"
center = [0.0, 0.0]
radius = 3.0
strength = 10.0
antenna_agl = 15.0

[constraints]
min_segment_length = 0.2
max_turn_angle_deg = 60.0
max_track_length = 40.0
clearance_margin = 0.2
max_seen_km = {max_seen_km}

[planner]
segments = 12
swarm = 60
iterations = 60

[geo]
origin = [{ORIGIN[0]}, {ORIGIN[1]}, 0.0]

[terrain]
dem = "flat.tif"

[altitude]
min_agl = 30.0
max_agl = 150.0
max_climb_deg = 12.0
max_descent_deg = 12.0
''')
    return hp.load_scenario(path)


def test_a_seen_segment_adds_its_f_j_over_the_seen_length_as_the_formula_says(tmp_path):
    sc = _strip(tmp_path, 6.0)
    terrain = terrain_of(sc)
    z = 500.0 + 60.0  # over the flat plain: inside the range every point is in plain sight
    p, q = np.array([-1.0, 1.0, z]), np.array([1.0, 1.0, z])
    # By hand: the whole segment is seen (slant range under 3 km everywhere), so seen = 2 km;
    # f_j = K / d^4 at x = -0.6, 0, 0.6 (y = 1): d^2 = 1.36, 1, 1.36.
    by_hand = 2.0 * (10.0 / 1.36 ** 2 + 10.0 / 1.0 + 10.0 / 1.36 ** 2) / 3.0
    assert los_exposure(sc, terrain, np.array([p, q])) == pytest.approx(by_hand, rel=1e-6)
    # Hidden (far outside the range): nothing.
    far = np.array([[-9.0, 0.0, z], [-8.0, 0.0, z]])
    assert los_exposure(sc, terrain, far) == 0.0


def _seen_km_by_sampling(sc, nodes, step_m=20.0):
    """Seen length along the track by the SPEC's condition sampled on each sight line (the
    DEM read by rasterio, placed by its own geotransform), every step_m along the track."""
    ref = SourceSurface(sc.terrain.dem, *sc.geo.origin[:2])
    t = sc.threats[0]
    a = np.asarray(t.center, float)
    z_a = float(ref.height(a[None])[0]) + t.antenna_agl
    seen = 0.0
    for p, q in zip(nodes[:-1], nodes[1:]):
        length = float(np.hypot(*(q[:2] - p[:2]))) * 1000
        k = max(int(length / step_m), 1)
        for s in (np.arange(k) + 0.5) / k:
            x = p + s * (q - p)
            d = float(np.hypot(*(x[:2] - a)))
            if math.hypot(d, (x[2] - z_a) / 1000) > t.radius:
                continue
            u = np.linspace(0, 1, 200)[1:-1]
            pts = a + u[:, None] * (x[:2] - a)
            line = z_a + u * (x[2] - z_a)
            earth = ref.height(pts) + 1000 * u * (1 - u) * d * d / (2 * DEFAULT_K * EARTH_RADIUS_KM)
            if (line > earth).all():
                seen += length / k / 1000
    return seen


@pytest.mark.slow
def test_an_allowance_to_be_seen_plans_the_least_exposed_way(tmp_path):
    hidden_only = hp.plan(_strip(tmp_path, 0.0), seed=1)
    assert not hidden_only.final.audit.passed  # no hidden way: every crossing is seen
    sc = _strip(tmp_path, 6.0)
    res = hp.plan(sc, seed=1)
    assert res.final.audit.passed and res.final.name == "refined"
    assert any("a gate is opened along the least-exposed way" in n for n in res.notes)
    sampled = _seen_km_by_sampling(sc, res.final.nodes)
    proven = max(c.value for c in res.final.audit.checks
                 if c.constraint == "line_of_sight" and c.item.startswith("track /"))
    # The proof is an upper bound; the samples see at most that, and at least the shortest
    # crossing of the radar's range inside the map (its chord 2 km off centre: 4.47 km).
    assert sampled <= proven + 0.05 and proven <= sc.constraints.max_seen_km
    assert sampled >= 2 * math.sqrt(3.0 ** 2 - 2.0 ** 2) - 0.3
    # J counts the exposure: more than the track's length terms alone.
    assert res.final.threat_cost == pytest.approx(
        sc.cost.w_threat * los_exposure(sc, terrain_of(sc), res.final.nodes), rel=1e-9)
    assert res.final.threat_cost > 0
