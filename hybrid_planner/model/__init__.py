"""The scenario as data: its dataclasses, the schema its keys are read and written by, and the
checks a scenario must pass. Above the ground (a DEM path is a key), below every stage."""
