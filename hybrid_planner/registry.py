"""The one table of names that other modules, the CLI and the tests read (as cvxpy keeps its
solvers in one table): global searches with their capability flags, export formats, and the
refinement stages in the order the pipeline runs them. Names only: implementations live in
their modules and map these names (a test keeps both in step)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Algorithm:
    name: str
    label: str
    peer: bool
    """A stronger peer beside the paper's three (not the paper's own)."""
    needs: str | None = None
    """Optional package it needs (an extra), or None."""


ALGORITHMS: dict[str, Algorithm] = {a.name: a for a in (
    Algorithm("gpso", "Gradient PSO", peer=False),
    Algorithm("pso", "PSO", peer=False),
    Algorithm("ga", "GA", peer=False),
    Algorithm("cmaes", "CMA-ES", peer=True, needs="cma"),
    Algorithm("de", "Differential evolution", peer=True),
)}

#: Export formats: name -> what it writes.
EXPORT_FORMATS: dict[str, str] = {
    "geojson": "GeoJSON (RFC 7946): track, waypoints, threats and zones",
    "kml": "KML: track, waypoints, threats and zones",
    "qgc": "QGroundControl .plan: mission and geofence",
    "wpl": "QGC WPL 110 (Mission Planner) waypoints",
}

@dataclass(frozen=True)
class RefineStage:
    module: str
    """Module holding the stage's solvers (refine/stages.py)."""
    solvers: tuple[str, ...]
    """Its solver classes in that module, asked in this order: the first whose
    `accepts(problem, settings)` holds runs `apply(problem, nodes, settings, fixed)`."""
    settings: str
    """Name of its settings class in that module (its defaults when PlanSettings has none)."""
    field: str
    """PlanSettings field that holds its settings."""
    label: str
    """How reports name it."""


#: Packages loaded only when a function needs them: the solvers, the figures, the cluster, the
#: raster and projection libraries (rasterio with its geotransform type, affine), the optional
#: peers and the progress bar. An import of one sits inside a function, or at the top of a
#: module that is itself imported only inside functions (refine/nlp.py, report/figures.py,
#: ...); every other import sits at a module's top, where the layer and circle checks see it
#: (tests/test_architecture.py).
LAZY_BACKENDS = ("casadi", "cvxpy", "clarabel", "scipy", "matplotlib", "dask", "rasterio",
                 "affine", "pyproj", "cma", "tqdm")

#: Refinement stages, in the order the pipeline runs them on every candidate (each stage starts
#: from the last flyable track before it): a new stage is its solvers and one line here.
REFINE_STAGES: dict[str, RefineStage] = {
    "convex": RefineStage("hybrid_planner.refine.stages", ("TerrainConvex", "PlanarConvex"),
                          "ConvexSettings", "convex", "convex"),
    "refined": RefineStage("hybrid_planner.refine.stages", ("TerrainNlp", "PlanarNlp"),
                           "NlpSettings", "nlp", "NLP"),
}
