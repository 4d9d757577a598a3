"""The scenario schema stated once (issue 26): each table's keys, reader, TOML lines and
hashed dictionary come from its dataclass fields (hybrid_planner/schema.py). Checked by hand
(messages and documentation lines written out here), by a round trip of random tables through
the TOML writer and the reader, and by the content hashes of committed scenarios, which must
not move."""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hybrid_planner as hp
from hybrid_planner.model import schema
from hybrid_planner.errors import InputError
from hybrid_planner.model.scenario import (TABLES, Constraints, CostWeights, PlannerSettings, Scenario,
                                     Vehicle, parse_scenario, scenario_to_toml)

ROOT = Path(__file__).resolve().parents[1]


def test_the_keys_command_documents_every_key_of_every_table(capsys):
    from hybrid_planner.cli.main import main

    assert main(["keys"]) == 0
    out = capsys.readouterr().out.splitlines()
    for table, cls in TABLES.items():
        header = f"[[{table}]]" if table in ("threats", "zones") else f"[{table}]"
        start = out.index(header)
        listed = [line.split(" (")[0].strip() for line in out[start + 1:]
                  if line.startswith("  ")][:len(schema.keys(cls))]
        assert listed == list(schema.keys(cls))
    # Written out by hand from the reader's rules.
    assert "  max_turn_angle_deg (number, default 60; > 0, < 180): theta_max, degrees" in out
    top = out[out.index("top level") + 1:out.index("[[threats]]")]
    assert [line.split(" (")[0].strip() for line in top] == [
        k for k in schema.keys(Scenario) if k not in TABLES and k != "threats"]
    assert "  start (point, required): S, local km" in top
    assert '  name (text, default "Threat N"): display name, e.g. "Radar 1"' in out
    assert any(line.startswith("  min_agl (number, required; >= 0, <= 20000)") for line in out)
    assert main(["keys", "bogus"]) == 2
    assert "unknown table 'bogus'" in capsys.readouterr().err


@pytest.mark.parametrize("table, key, value, message", [
    ("constraints", "max_turn_angle_deg", 180, "must be < 180, got 180"),
    ("constraints", "max_track_length", 0, "must be > 0, got 0"),
    ("cost", "w_agl", "x", "must be a number, got str"),
    ("planner", "swarm", 3, "must be >= 4, got 3"),
    ("planner", "encoding", "polar", "must be one of lateral, free, got 'polar'"),
    ("planner", "iterations", 2.5, "must be an integer, got float"),
    ("vehicle", "cruise_speed", math.inf, "must be finite, got inf"),
    ("constraints", "max_turn_angle", 30, "unknown key 'max_turn_angle' (did you mean "
                                          "'max_turn_angle_deg'?)"),
])
def test_each_key_is_checked_by_its_schema(table, key, value, message):
    data = tomllib.loads((ROOT / "scenarios" / "zurich.toml").read_text())
    data.setdefault(table, {})[key] = value
    with pytest.raises(InputError) as err:
        parse_scenario(data, "s.toml", check=False)
    assert str(err.value).endswith(message)


def _value(spec: schema.Key, default):
    if spec.kind == "integer":
        return st.integers(int(spec.lo or 0), 400)
    if spec.kind == "text":
        return st.sampled_from(spec.choices) if spec.choices else st.text(min_size=1, max_size=5)
    lo = spec.lo if spec.lo is not None else 0.0
    hi = min(spec.hi if spec.hi is not None else 1e6, 1e6)
    numbers = st.floats(lo, hi, exclude_min=spec.lo_open, exclude_max=spec.hi_open,
                        allow_nan=False)
    return st.one_of(st.none(), numbers) if default is None else numbers


def _table(cls):
    return st.fixed_dictionaries({name: _value(spec, default)
                                  for name, spec, default in schema.specs(cls)})


@settings(max_examples=60, deadline=None)
@given(constraints=_table(Constraints), cost=_table(CostWeights), planner=_table(PlannerSettings),
       vehicle=_table(Vehicle))
def test_tables_written_by_the_schema_read_back_as_they_were(constraints, cost, planner, vehicle):
    base = hp.load_scenario(ROOT / "scenarios" / "zurich.toml")
    constraints["max_track_length"] = max(constraints["max_track_length"], 1e5)  # reachable
    if vehicle["cruise_speed"] is None:  # a rate limits the climb at the cruise speed
        vehicle["max_climb_rate_ms"] = vehicle["max_descent_rate_ms"] = None
    if cost["w_length"] == 0 and cost["w_threat"] == 0:
        cost["w_length"] = 1.0
    cost["w_agl"] = 0.0  # needs terrain
    sc = replace(base, constraints=Constraints(**constraints), cost=CostWeights(**cost),
                 planner=PlannerSettings(**planner), vehicle=Vehicle(**vehicle))
    back = parse_scenario(tomllib.loads(scenario_to_toml(sc)), "s.toml", check=False)
    for table in ("constraints", "cost", "planner", "vehicle"):
        assert getattr(back, table) == getattr(sc, table)
    assert back.content_hash() == sc.content_hash()


def test_committed_content_hashes_did_not_move():
    """Hashes key batch results and name committed reports: the schema's `hashed` rules must
    give the ones the hand-written dictionary gave (recorded before the schema)."""
    recorded = {"paper.toml": "b16146164bee6c38", "zurich.toml": "696993911e8841cc",
                "jacksboro.toml": "0bc89022692715be", "jacksboro-masking.toml": "2ae9504a3db50f2e",
                "spso-christmas.toml": "fd0dbf03840ad92e",
                "generated-zones/zones-7-01.toml": "4d9448ec093fc4bb"}
    for name, digest in recorded.items():
        assert hp.load_scenario(ROOT / "scenarios" / name).content_hash() == digest, name
