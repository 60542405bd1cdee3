"""The study runner: declarative study files, resumable parallel sweeps, reports.

* study files: ``spec`` (load/parse), ``spec_types`` (the dataclasses), ``spec_reader``, ``spec_tables`` and
  ``spec_cases`` (the validation, table by table);
* the results store: ``store``; the nesting of cases and its closure: ``nesting``;
* running: ``runner`` (the run), ``planning`` (the units), ``payloads`` (their inputs and keys), ``workers`` (what a
  worker process does), ``executors`` (local processes or Dask); ``threads`` (one compute thread per process);
* reports: ``report`` (write_report), ``manifest``, ``columns`` and ``table`` (the tidy table), ``walk_columns``,
  ``figures``, ``markdown``, ``cosim_section``, ``k_sweep_report``, ``outputs`` (the files); ``verify`` (the physics
  re-check); ``publish`` (into studies/reports/).

``spec``, ``runner`` and ``report`` re-export the public names of the modules they are made of. Heavy imports (JAX,
Dask, matplotlib) happen only where they are used.
"""
