"""The cost J (SPEC §1): threats, zones and length, exact and vectorised over a population."""
