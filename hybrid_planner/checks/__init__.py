"""The independent audit: every constraint recomputed from the nodes alone, no solver imported."""
