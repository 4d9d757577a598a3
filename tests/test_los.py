"""Radar line of sight over the DEM (SPEC §8; issue 28, the model and its proof): masking
ceilings and proven seen lengths, against an independent reference: jacksboro.tif read whole
(tests/dem_reference.py) and every sight line sampled by brute force every 5 m."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import hybrid_planner as hp
from hybrid_planner.earth.terrain import terrain_of
from hybrid_planner.earth.terrain.los import DEFAULT_K, EARTH_RADIUS_KM, LosRadar, ceiling, sight

from dem_reference import SourceSurface

ROOT = Path(__file__).resolve().parents[1]
JACKSBORO = ROOT / "scenarios" / "terrain" / "jacksboro.tif"


@pytest.fixture(scope="module")
def ground():
    sc = hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    return sc, terrain_of(sc), SourceSurface(JACKSBORO, *sc.geo.origin[:2])


def radar_at(surface, center, antenna_agl=15.0, range_km=12.0, name="Radar 1"):
    a = np.array(center, float)
    return a, LosRadar(name, tuple(a), float(surface.height(a[None])[0]) + antenna_agl, range_km)


def seen_by_brute_force(ref, a_xy, z_a, p_xy, z, k=DEFAULT_K, margin=0.0, step_m=5.0):
    """The SPEC's condition sampled along the sight line every step_m."""
    d = float(np.hypot(*(np.asarray(p_xy) - a_xy)))
    n = max(int(d * 1000 / step_m), 8)
    # Every step_m, and geometrically finer towards the antenna, where a rise a few metres
    # away lifts the ceiling far out (N / t is steep at small t).
    # (2,000 points a ratio of 1.006 apart: 0.3 m steps 50 m out, far finer than the grid.)
    t = np.unique(np.concatenate([np.linspace(0, 1, n + 1)[1:-1],
                                  np.geomspace(1e-6, 0.2, 2000)]))
    pts = np.asarray(a_xy) + t[:, None] * (np.asarray(p_xy) - a_xy)
    line = z_a + t * (z - z_a)
    earth = ref.height(pts) + 1000 * t * (1 - t) * d * d / (2 * k * EARTH_RADIUS_KM) - margin
    return bool((line > earth).all())


@pytest.mark.slow
def test_the_ceiling_separates_seen_from_hidden_as_the_sight_lines_do(ground):
    sc, surface, ref = ground
    a, radar = radar_at(surface, (-3.0, 4.0))
    rng = np.random.default_rng(1)
    pts = rng.uniform(-12, 12, (60, 2))
    M = ceiling(surface, radar, pts)
    checked = 0
    for p, m in zip(pts, M):
        if not math.isfinite(m):
            continue
        # 3 m above the ceiling the point is seen, 3 m below hidden (the reference's own
        # surface and sight lines; the ceiling is exact up to a millimetre or so).
        assert seen_by_brute_force(ref, a, radar.antenna_z, p, m + 3.0)
        below = m - 3.0
        if below > float(ref.height(p[None])[0]):
            assert not seen_by_brute_force(ref, a, radar.antenna_z, p, below)
        checked += 1
    assert checked >= 50


def test_refraction_and_margin_raise_the_ceiling_as_the_formula_says(ground):
    sc, surface, _ = ground
    a = np.array([-3.0, 4.0])
    radar = LosRadar("r", tuple(a), float(surface.height(a[None])[0]) + 15.0, 30.0)
    p = np.array([[9.0, -8.0]])
    base = ceiling(surface, radar, p)[0]
    # A margin makes "hidden" harder to claim: it never raises the ceiling; nor does a
    # flatter earth (larger k).
    assert ceiling(surface, radar, p, margin_m=10.0)[0] <= base + 1e-9
    assert ceiling(surface, radar, p, k=100.0)[0] <= base + 1e-9


@pytest.mark.slow
def test_a_proven_hidden_segment_is_hidden_at_every_sample_and_a_seen_one_is_seen(ground):
    sc, surface, ref = ground
    a, radar = radar_at(surface, (-3.0, 4.0))
    rng = np.random.default_rng(7)
    hidden = seen_some = 0
    for _ in range(12):
        p_xy, q_xy = rng.uniform(-10, 10, (2, 2))
        hp_, hq = surface.height(np.array([p_xy, q_xy]))
        agl = rng.uniform(20, 200, 2)
        p, q = np.array([*p_xy, hp_ + agl[0]]), np.array([*q_xy, hq + agl[1]])
        s = sight(surface, radar, p, q)
        # Brute force every ~50 m of the segment: each point's own sight line.
        n = max(int(np.hypot(*(q_xy - p_xy)) * 20), 8)
        samples = [p + t * (q - p) for t in np.linspace(0, 1, n + 1)]
        inside = [x for x in samples
                  if math.dist((*x[:2], x[2] / 1000), (*a, radar.antenna_z / 1000)) <= 12.0]
        flags = [seen_by_brute_force(ref, a, radar.antenna_z, x[:2], x[2]) for x in inside]
        if s.seen_km == 0.0:
            hidden += 1
            assert not any(flags), "proven hidden, but a sample is seen"
        else:
            seen_some += 1
            # The bound covers what the samples see: their share of the segment at most it.
            length = float(np.hypot(*(q_xy - p_xy)))
            assert sum(flags) / max(len(samples), 1) * length <= s.seen_km + 2 * length / n
    assert hidden and seen_some  # both kinds were tried


def test_outside_the_slant_range_nothing_is_seen_exactly(ground):
    sc, surface, _ = ground
    radar = LosRadar("r", (0.0, 0.0), float(surface.height(np.zeros((1, 2)))[0]) + 15.0, 2.0)
    p, q = np.array([5.0, -5.0, 900.0]), np.array([5.0, 5.0, 900.0])
    s = sight(surface, radar, p, q)
    assert s.seen_km == 0.0 and "slant range" in s.proven


def test_an_antenna_on_a_mast_above_open_ground_sees_a_high_track(ground):
    sc, surface, ref = ground
    a = np.array([0.0, 0.0])
    radar = LosRadar("r", tuple(a), float(surface.height(a[None])[0]) + 300.0, 5.0)
    p = np.array([1.0, 1.0, radar.antenna_z + 200.0])
    q = np.array([2.0, 1.0, radar.antenna_z + 200.0])
    s = sight(surface, radar, p, q)
    assert s.seen_km == pytest.approx(1.0, abs=1e-9)  # all of it, proven seen
    assert s.worst_margin_m < 0


def jacksboro_los(**radar):
    import tomllib

    from hybrid_planner.model.scenario import parse_scenario

    data = tomllib.loads((ROOT / "scenarios" / "jacksboro.toml").read_text())
    data["terrain"]["dem"] = str(JACKSBORO)
    data["threats"][0].update(radar)
    return parse_scenario(data, "los.toml"), data


@pytest.mark.slow
def test_the_audit_proves_what_a_line_of_sight_radar_sees():
    sc, _ = jacksboro_los(antenna_agl=300.0)
    res = hp.plan(sc, seed=1)  # the planner keeps off its disc: outside its slant range
    audit = res.final.audit
    los = [c for c in audit.checks if c.constraint == "line_of_sight"]
    assert len(los) == len(res.final.nodes) - 1 + 1 and audit.passed
    assert all(c.value == 0.0 for c in los)
    # Straight over the radar at 100 m above the terrain: a 300 m mast sees it.
    surface = terrain_of(sc)
    xy = np.array([[-11.0, 8.0], [-3.0, 4.0], [11.0, -8.0]])
    nodes = np.column_stack([xy, surface.height(xy) + 100.0])
    bad = hp.audit_track(sc, nodes)
    fails = [c for c in bad.failures() if c.constraint == "line_of_sight"]
    assert fails and any("Radar 1" in c.item for c in fails)
    assert any(c.item.startswith("track / all line-of-sight radars") for c in fails)
    # The disc's own clearance is not what judges it (it is the line of sight).
    assert not any(c.constraint == "clearance" and "Radar 1" in c.item for c in bad.checks)


@pytest.mark.parametrize("key, value, match", [
    ("antenna_agl", -5.0, "antenna_agl: must be > 0"),
    ("antenna_agl", 1.0e6, "antenna_agl: must be <= 1000"),
])
def test_hostile_antennas_are_refused_by_name(key, value, match):
    from hybrid_planner.errors import InputError

    with pytest.raises(InputError, match=match):
        jacksboro_los(**{key: value})


def test_refraction_and_a_radar_off_the_dem_are_refused_by_name():
    import tomllib

    from hybrid_planner.errors import InputError
    from hybrid_planner.model.scenario import parse_scenario

    _, data = jacksboro_los(antenna_agl=15.0)
    for k in (0.0, 1e-9):  # a tiny k bulges the earth over every sight line: a blind radar
        data["terrain"]["refraction_k"] = k
        with pytest.raises(InputError, match="refraction_k: must be >= 0.5"):
            parse_scenario(data, "los.toml")
    data["terrain"]["refraction_k"] = 1.3333
    data["threats"][0]["center"] = [40.0, 40.0]
    data["bounds"] = [[-13.5, -14.5], [13.5, 14.5]]
    with pytest.raises(InputError, match=r"threats\[0\]\.center: .*outside the DEM"):
        parse_scenario(data, "los.toml")
    # The keys travel: to_dict and the TOML writer keep them, discs keep their old hashes.
    data["threats"][0]["center"] = [-3.0, 4.0]
    data["constraints"].update(los_margin_m=2.0, max_seen_km=0.5)
    sc = parse_scenario(data, "los.toml")
    d = sc.to_dict()
    assert d["threats"][0]["antenna_agl"] == 15.0 and "antenna_agl" not in d["threats"][1]
    assert d["constraints"]["max_seen_km"] == 0.5 and d["terrain"]["refraction_k"] == 1.3333
    from hybrid_planner.model.scenario import scenario_to_toml

    again = parse_scenario(tomllib.loads(scenario_to_toml(sc)), "again.toml")
    assert again.threats[0].antenna_agl == 15.0 and again.constraints.los_margin_m == 2.0


def test_a_margin_claims_less_hidden_never_more(ground):
    # The margin is the terrain's rise above the sight line a hidden point needs: a huge one
    # leaves nothing hidden within range (a margin cannot be used to call a track hidden).
    sc, surface, _ = ground
    a = np.array([-3.0, 4.0])
    radar = LosRadar("r", tuple(a), float(surface.height(a[None])[0]) + 15.0, 6.0)
    xy = np.array([[-1.0, 3.0], [-5.0, 5.0]])
    p, q = (np.array([*x, h + 40.0]) for x, h in zip(xy, surface.height(xy)))
    plain = sight(surface, radar, p, q)
    blind = sight(surface, radar, p, q, margin_m=5000.0)
    length = float(np.hypot(*(q[:2] - p[:2])))
    assert blind.seen_km >= plain.seen_km and blind.seen_km == pytest.approx(length, rel=1e-9)
