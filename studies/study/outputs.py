"""The files of a study's output directory (besides the results store, ``units/``), and how they are written:
each into a temporary file first, then renamed into place, so a reader never sees half a file."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd

#: Which stored units make up the study as last run, and how that run went (:mod:`studies.study.manifest`).
MANIFEST = "manifest.json"
#: The tidy table (:func:`studies.study.table.study_table`), as CSV and as Parquet.
TABLE_CSV = "table.csv"
TABLE_PARQUET = "table.parquet"
#: One row per stored unit (:func:`studies.study.table.units_table`).
UNITS_CSV = "units.csv"
#: The preliminary study's K sweep (:mod:`studies.study.k_sweep_report`).
K_SWEEP_CSV = "k_sweep.csv"
REPORT_MD = "report.md"
#: The directory of the figures (PNG).
FIGURES = "figures"


def write_text(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    tmp = path.with_name(path.name + ".tmp")
    with naming(path):
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    return path


def write_frame(df: pd.DataFrame, path: Path, kind: str) -> None:
    """Write ``df`` to ``path`` atomically, as ``"csv"`` (17 significant digits) or ``"parquet"``."""
    tmp = path.with_name(path.name + ".tmp")
    with naming(path):
        if kind == "csv":
            df.to_csv(tmp, index=False, float_format="%.17g")
        else:
            df.to_parquet(tmp, index=False)
        os.replace(tmp, path)


@contextmanager
def naming(path: Path) -> Iterator[None]:
    """An OSError raised without a file name (a full disk while a library writes) gets ``path`` as its name, so that
    the one-line error of the command line says which file could not be written."""
    try:
        yield
    except OSError as exc:
        if exc.filename is not None or exc.errno is None:
            raise
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
