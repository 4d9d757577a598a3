"""Many plans at once: compare, batch (local or Dask), generated suites, the SPSO benchmark."""
