"""space/nodes.py: a track's layout, by hand-computed values."""

import math

import numpy as np
import pytest

from conftest import ROOT
from hybrid_planner.model.scenario import Scenario
from hybrid_planner.space import nodes as layout

FLAT = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 10.0]])          # legs 5 and 6 km
HIGH = np.array([[0.0, 0.0, 100.0], [3.0, 4.0, 100.0], [3.0, 10.0, 8100.0]])  # climbs 8 km


def test_a_flat_track_has_its_ground_and_no_heights():
    assert not layout.has_heights(FLAT) and layout.heights(FLAT) is None
    xy, z = layout.split(FLAT)
    assert z is None and np.array_equal(xy, FLAT)
    assert layout.joined(xy, None) is xy


def test_a_track_over_terrain_splits_into_ground_and_heights_and_back():
    xy, z = layout.split(HIGH)
    assert layout.has_heights(HIGH) and xy.flags.c_contiguous and xy.shape == (3, 2)
    assert np.array_equal(z, [100.0, 100.0, 8100.0])
    assert np.array_equal(layout.joined(xy, z), HIGH)
    assert np.array_equal(layout.ground(HIGH), FLAT)


def test_lengths_over_the_ground_and_as_flown():
    assert np.allclose(layout.ground_legs_km(HIGH), [5.0, 6.0])
    assert np.allclose(layout.along_km(HIGH), [0.0, 5.0, 11.0])
    # The second leg climbs 8,000 m over 6 km: 10 km flown (z is in metres, x and y in km).
    assert np.allclose(layout.legs_km(HIGH), [5.0, 10.0])
    assert layout.track_km(HIGH) == pytest.approx(15.0)
    assert layout.track_km(FLAT) == pytest.approx(11.0)
    assert layout.track_km(FLAT.tolist()) == pytest.approx(11.0)


def test_a_scenario_says_how_many_columns_its_track_has(paper):
    from hybrid_planner.interop.loading import load_scenario

    assert layout.dims(paper) == 2
    assert layout.dims(load_scenario(ROOT / "scenarios" / "jacksboro.toml")) == 3
    flat = Scenario(name="t", start=(0.0, 0.0), goal=(1.0, 0.0), bounds=((-1, -1), (2, 2)),
                    threats=())
    assert layout.dims(flat) == 2
    assert math.isclose(layout.track_km(np.array([flat.start, flat.goal])), 1.0)
