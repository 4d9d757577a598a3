"""The SPSO benchmark (Phung & Ha 2021, SPEC §6) in its own units, beside the planner.

`model.py` holds the repository's scenario (its CreateModel), `cost.py` its MyCost for a
whole population at once, `algorithm.py` the spherical-vector PSO of its SPSO_MAIN. Pixels for
x and y (1-based, as MATLAB indexes the DEM), metres above the terrain for z.
"""

from .algorithm import SpsoResult, spso
from .cost import my_cost
from .model import SpsoModel, load_model

__all__ = ["SpsoModel", "SpsoResult", "load_model", "my_cost", "spso"]
