"""Clear chords along the shortest way round (refine/links.py, issue 25's winding shapes): the
walk's chords keep the margin (checked by shapely's distances and by the audit, neither of
which the walk uses) and the turn limit, and the rescue it seeds plans S out of a spiral with
the scenario's own segment count, where before no stage passed."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

import hybrid_planner as hp
from hybrid_planner.geometry.shapes import obstacle_pieces
from hybrid_planner.geometry.simplify import simplified
from hybrid_planner.model.scenario import parse_scenario
from hybrid_planner.refine.common import RefineProblem
from hybrid_planner.refine.links import chord_seed, chords_needed, clear_chords
from hybrid_planner.refine.nlp import NlpSettings, refine_nlp
from hybrid_planner.status import Status


def _scenario(threats=(), zones=(), segments=20, start=(2.0, 50.0), goal=(98.0, 52.0),
              turn=60.0, margin=1.0):
    return parse_scenario({
        "name": "links", "start": list(start), "goal": list(goal), "bounds": [[0, 0], [100, 100]],
        "threats": [{"name": f"T{i}", "center": list(c), "radius": r} for i, (c, r)
                    in enumerate(threats)],
        "zones": [{"name": f"Z{i}", "polygon": [list(p) for p in poly]}
                  for i, poly in enumerate(zones)],
        "constraints": {"min_segment_length": 0.5, "max_turn_angle_deg": turn,
                        "max_track_length": 400.0, "clearance_margin": margin},
        "planner": {"segments": segments}}, "links")


def test_open_water_needs_one_chord():
    sc = _scenario()
    assert chords_needed(sc) == 1
    nodes = chord_seed(sc, 5)
    assert len(nodes) == 6 and np.allclose(nodes[[0, -1]], [sc.start, sc.goal])
    assert hp.audit_track(sc, nodes).passed


def test_chords_round_a_disc_keep_the_margin_by_shapely():
    sc = _scenario(threats=[((50.0, 51.0), 20.0)])
    m = sc.constraints.clearance_margin
    path = np.array([[2.0, 50.0], [50.0, 80.0], [98.0, 52.0]])  # round the top, well clear
    nodes = clear_chords(path, obstacle_pieces(sc), m)
    disc = shapely.Point(50.0, 51.0)
    gaps = [shapely.LineString([a, b]).distance(disc) - 20.0 for a, b in zip(nodes[:-1], nodes[1:])]
    assert min(gaps) >= m - 1e-9
    # The straight way is blocked: the walk cannot take S to T in one chord.
    assert clear_chords(np.array([sc.start, sc.goal]), obstacle_pieces(sc), m) is None


@settings(max_examples=25, deadline=None)
@given(discs=st.lists(st.tuples(st.floats(20, 80), st.floats(10, 90), st.floats(3, 12)),
                      min_size=1, max_size=6),
       turn=st.sampled_from([30.0, 45.0, 60.0, 90.0]))
def test_a_chord_seed_passes_the_audits_clearance_and_turn_checks(discs, turn):
    threats = [((x, y), r) for x, y, r in discs
               if math.hypot(x - 2, y - 50) > r + 2 and math.hypot(x - 98, y - 52) > r + 2]
    sc = _scenario(threats=threats, turn=turn, segments=30)
    nodes = chord_seed(sc, 30)
    if nodes is None:
        return  # no walk (closed, or too sharp): nothing is claimed
    audit = hp.audit_track(sc, nodes)
    judged = {"clearance", "max_turn_angle"}
    assert not [c for c in audit.failures() if c.constraint in judged], audit.failures()
    assert len(nodes) == 31


def _spiral(n=1000):
    t = np.linspace(0, 6 * math.pi, n // 2)
    r = 5 + 8 * t / (2 * math.pi)
    outer = np.column_stack([r * np.cos(t), r * np.sin(t)])
    inner = np.column_stack([(r - 2.5) * np.cos(t), (r - 2.5) * np.sin(t)])[::-1]
    return np.vstack([outer, inner]) + 50


def _in_the_spiral(segments: int):
    """benchmarks/bench_shapes.py's case: S inside the spiral's largest bay."""
    poly = _spiral()
    p = shapely.Polygon(poly)
    bays = p.convex_hull.difference(p.buffer(1.5))
    bay = max(getattr(bays, "geoms", [bays]), key=lambda g: g.area).representative_point()
    return _scenario(zones=[poly], start=(bay.x, bay.y), segments=segments)


@pytest.mark.slow
def test_s_inside_a_spiral_plans_with_its_own_segment_count():
    """benchmarks/bench_shapes.py's spiral with S in its bay: no stage passed at 30 segments
    (the resampled shortest path and the swarm cut the spiral's corners). A 30-segment track
    that holds every constraint exists (the chord seed itself passes the audit), and the plan
    now ends with one."""
    sc = _in_the_spiral(30)
    seed = chord_seed(sc, 30)
    assert seed is not None and hp.audit_track(sc, seed).passed
    res = hp.plan(sc, seed=1)
    assert res.final.audit.passed
    assert any(c.source == "chords" for c in res.candidates)
    # Round the spiral, not through it: at least the lower bound's length.
    assert res.final.audit.track_length >= res.lower_bound.length - 1e-6
    # The NLP's own answer, not a fallback to the convex stage: the chord start is clear of
    # the planning geometry too, so the NLP starts feasible and polishes it.
    assert res.final.name == "refined" and res.final.status.has_solution, res.notes
    chords = next(c for c in res.candidates if c.source == "chords")
    assert res.candidates[res.winner] is chords
    # Asked for before the NLP: its polish set the bar, and the candidates whose convex
    # tracks still cut through the spiral's walls (by shapely) are not repaired at all: they
    # miss their clearances by more than REPAIR_REACH of |T - S|.
    others = [c for c in res.candidates if c is not chords]
    walls = shapely.Polygon(_spiral())
    assert others
    for c in others:
        assert shapely.LineString(c.stages["convex"].nodes).intersection(walls).length > 0.5
        refined = c.stages["refined"]
        assert refined.status is Status.SKIPPED and "short" in refined.message, refined.message


@pytest.mark.slow
def test_the_nlp_never_leaves_a_clear_start_through_a_wall_it_had_no_slot_for():
    """Pieces get slots within NlpSettings.reach of the start; from a start winding round the
    spiral the NLP's first answer cut through the next turn's wall (no slot: beyond the
    reach), and every later round from there crossed another ('unmodelled threat pairs
    still crossed'). Now the NLP steps back to the clear start held in a trust region no
    unslotted piece can be reached from. Judged by the exact clearances, computed apart."""
    sc = _in_the_spiral(30)
    work = simplified(sc, "plan")
    problem = RefineProblem.from_scenario(work)
    seed = chord_seed(sc, 30)
    assert problem.clearances(seed).min() >= -1e-6  # clear of the planning geometry itself
    out = refine_nlp(problem, seed)
    assert out.status.has_solution, out.message
    assert problem.clearances(out.nodes).min() >= -1e-6
    assert shapely.LineString(out.nodes).distance(shapely.Polygon(_spiral())) >= 1.0 - 1e-6
    assert hp.audit_track(sc, out.nodes).passed
    length = lambda t: float(np.hypot(*np.diff(t, axis=0).T).sum())  # noqa: E731
    assert length(out.nodes) < length(seed)  # it did polish
    # Held from its first round (the pipeline's setting for the chord rescue): no free
    # round to throw away, and the answer keeps every clearance as exactly.
    held = refine_nlp(problem, seed, NlpSettings(hold_start=True))
    assert held.status.has_solution, held.message
    assert problem.clearances(held.nodes).min() >= -1e-6
    assert shapely.LineString(held.nodes).distance(shapely.Polygon(_spiral())) >= 1.0 - 1e-6
    assert hp.audit_track(sc, held.nodes).passed
    assert held.iterations < out.iterations, (held.iterations, out.iterations)
    assert length(held.nodes) < length(seed)


@pytest.mark.slow
def test_too_few_segments_for_the_way_round_is_named_with_the_count_that_would_do():
    sc = _in_the_spiral(16)
    needed = chords_needed(sc)
    assert needed is not None and needed > 16
    res = hp.plan(sc, seed=1)
    assert not res.final.audit.flyable
    assert any(f"takes {needed} straight segments" in n and "segments = " in n
               for n in res.notes)


@pytest.mark.slow
def test_auto_segments_in_2d_start_from_the_clear_chords_the_way_round_takes():
    sc = _in_the_spiral(12)
    from dataclasses import replace

    auto = replace(sc, planner=replace(sc.planner, auto_segments=True))
    needed = chords_needed(sc)
    res = hp.plan(auto, seed=1)
    assert res.final.audit.passed
    assert res.notes[0].startswith(f'Segments chosen by the planner (segments = "auto"): tried '
                                   f'{needed}')
    assert len(res.final.nodes) - 1 >= needed
