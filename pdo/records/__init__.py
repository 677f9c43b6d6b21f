"""A run's records on disk: the run directory's layout, its CSV logs, locks, summary, provenance,
file helpers, TensorBoard scalars and figures."""
