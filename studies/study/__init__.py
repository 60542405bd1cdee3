"""The study runner: declarative study files, resumable parallel sweeps, reports (issue #8).

``spec`` (TOML schema and validation), ``store`` (atomic results store), ``runner`` (local
processes or Dask), ``report`` (table, figures, report.md). Heavy imports (JAX, Dask,
matplotlib) happen only where they are used.
"""
