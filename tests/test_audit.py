"""The audit recomputes constraints from nodes alone; checked on hand-made tracks."""

import math

import numpy as np
import pytest

from hybrid_planner.checks.audit import audit_track
from hybrid_planner.model.scenario import Constraints, PlannerSettings, Scenario, Threat


def scen(**cons):
    c = Constraints(**{"min_segment_length": 10.0, "max_turn_angle_deg": 60.0,
                       "max_track_length": 300.0, "clearance_margin": 1.0, **cons})
    return Scenario(name="a", start=(0.0, 0.0), goal=(100.0, 0.0),
                    bounds=((-50.0, -50.0), (150.0, 50.0)),
                    threats=(Threat("A", "radar", (50.0, 20.0), 10.0, 1e9),),
                    constraints=c, planner=PlannerSettings(segments=2))


def test_clear_track_passes_with_exact_values():
    nodes = np.array([[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]])
    a = audit_track(scen(), nodes)
    assert a.passed and a.flight_ok
    assert a.min_clearance == pytest.approx(10.0)  # 20 from the centre, radius 10
    assert a.track_length == pytest.approx(100.0)
    assert a.max_turn_angle_deg == pytest.approx(0.0, abs=1e-6)


def test_each_failure_is_reported_with_its_margin():
    # Up to (50, 12), 2 km inside the disc at its closest; turn 2*atan(12/50).
    nodes = np.array([[0.0, 0.0], [50.0, 12.0], [100.0, 0.0]])
    a = audit_track(scen(max_turn_angle_deg=20.0), nodes)
    turn = math.degrees(2 * math.atan2(12, 50))
    fails = {c.constraint: c for c in a.failures()}
    assert set(fails) == {"max_turn_angle", "clearance"}
    assert fails["max_turn_angle"].value == pytest.approx(turn)
    assert fails["max_turn_angle"].margin == pytest.approx(20.0 - turn)
    assert a.min_clearance == pytest.approx(20.0 - 12.0 - 10.0)  # node (50, 12) is closest
    assert fails["clearance"].margin == pytest.approx(-2.0 - 1.0)
    assert not a.passed and not a.flight_ok
    assert a.checks[0].passed is False  # failures first


def test_tolerance_is_one_micrometre_not_more():
    # Clearance short of the margin by 5e-7 passes; by 5e-6 fails.
    for short, ok in ((5e-7, True), (5e-6, False)):
        y = 20.0 - 10.0 - 1.0 + short
        nodes = np.array([[0.0, y], [50.0, y], [100.0, y]])
        s = Scenario(name="a", start=(0.0, y), goal=(100.0, y), bounds=((-50.0, -50.0), (150.0, 50.0)),
                     threats=(Threat("A", "radar", (50.0, 20.0), 10.0, 1e9),),
                     constraints=scen().constraints, planner=PlannerSettings(segments=2))
        assert audit_track(s, nodes).passed is ok


def test_blind_crossing_is_flagged():
    # A disc crossed only in the first fifth of a segment: no 3-point sample lies inside.
    s = Scenario(name="b", start=(0.0, 0.0), goal=(100.0, 0.0), bounds=((-50.0, -50.0), (150.0, 50.0)),
                 threats=(Threat("B", "radar", (8.0, 3.0), 4.0, 1e9),),
                 constraints=scen().constraints, planner=PlannerSettings(segments=1))
    a = audit_track(s, np.array([[0.0, 0.0], [100.0, 0.0]]))
    assert a.blind_crossings == ("segment 1 / B",)
