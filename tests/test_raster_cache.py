"""The ceiling rasters' disk cache (terrain/raster_cache.py, issue 28): a raster is filed
under the digest of everything it comes from and read back whole in another process's stead;
a changed input or changed code is a new file; a broken file is computed again; "off" files
nothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import hybrid_planner as hp
from hybrid_planner.earth.terrain import los, raster_cache, terrain_of

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def masking(tmp_path, monkeypatch):
    monkeypatch.setenv(raster_cache.ENV, str(tmp_path / "cache"))
    monkeypatch.setattr(raster_cache, "_RASTERS", {})  # this process's own copies out of the way
    sc = hp.load_scenario(ROOT / "scenarios" / "jacksboro-masking.toml")
    return sc, terrain_of(sc), tmp_path / "cache" / "ceilings"


def test_a_raster_is_filed_and_read_back_whole(masking, monkeypatch):
    sc, terrain, folder = masking
    first = raster_cache.ceilings_of(sc, terrain)
    files = list(folder.glob("*.npz"))
    assert len(files) == 1
    monkeypatch.setattr(raster_cache, "_RASTERS", {})

    def not_again(*a, **k):
        raise AssertionError("computed again: the file was not read")

    monkeypatch.setattr(raster_cache, "ceiling_raster", not_again)  # the name it calls
    again = raster_cache.ceilings_of(sc, terrain)
    assert (again.x0, again.y0, again.step) == (first.x0, first.y0, first.step)
    assert np.array_equal(again.values, first.values)


def test_changed_inputs_or_code_are_new_files_and_broken_ones_are_computed_again(masking,
                                                                                 monkeypatch):
    import dataclasses

    sc, terrain, folder = masking
    first = raster_cache.ceilings_of(sc, terrain)
    wider = dataclasses.replace(sc, constraints=dataclasses.replace(sc.constraints,
                                                                    los_margin_m=5.0))
    monkeypatch.setattr(raster_cache, "_RASTERS", {})
    raster_cache.ceilings_of(wider, terrain)
    assert len(list(folder.glob("*.npz"))) == 2
    monkeypatch.setattr(raster_cache, "_code_digest", lambda: "another algorithm")
    monkeypatch.setattr(raster_cache, "_RASTERS", {})
    raster_cache.ceilings_of(sc, terrain)
    assert len(list(folder.glob("*.npz"))) == 3
    # A half-written file is no raster: computed again, the same as the first, and refiled.
    monkeypatch.undo()
    monkeypatch.setenv(raster_cache.ENV, str(folder.parent))
    monkeypatch.setattr(raster_cache, "_RASTERS", {})
    key = raster_cache._key(sc, terrain, los.radars_of(sc, terrain),
                            sc.terrain.refraction_k or los.DEFAULT_K, sc.constraints.los_margin_m,
                            (*sc.bounds[0], *sc.bounds[1]))
    target = folder / f"{key}.npz"
    assert target.is_file()
    target.write_bytes(target.read_bytes()[:100])
    again = raster_cache.ceilings_of(sc, terrain)
    assert np.array_equal(again.values, first.values)
    assert raster_cache._read(target, los.CeilingRaster) is not None


def test_off_files_nothing(masking, monkeypatch):
    sc, terrain, folder = masking
    monkeypatch.setenv(raster_cache.ENV, "off")
    assert raster_cache.ceilings_of(sc, terrain) is not None
    assert not folder.exists()
