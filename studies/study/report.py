"""Study reports: the tidy table (CSV + Parquet), the figures (PNG) and a one-page ``report.md``.

:func:`write_report` writes them from a study's unit records, :func:`report_dir` rebuilds them from an output
directory's manifest. The parts: :mod:`~studies.study.manifest` (which units make up the study),
:mod:`~studies.study.columns` and :mod:`~studies.study.table` (the tidy table; its walk columns in
:mod:`~studies.study.walk_columns`), :mod:`~studies.study.figures`, :mod:`~studies.study.markdown` and
:mod:`~studies.study.cosim_section` (report.md's text), :mod:`~studies.study.k_sweep_report` (the preliminary
study). This module re-exports their public names.
"""

from __future__ import annotations

from pathlib import Path

from .columns import COSIM_COLUMNS, MISSING, RECHECK_FAILED, TABLE_COLUMNS, saving_column, saving_label, table_columns
from .cosim_section import COSIM_DISAGREEMENT_PCT, EXCESS_DOMINANT, EXCESS_EXPLAINED, cosim_section
from .cosim_section import _disagreement as _disagreement
from .figures import FIGURE_FILES, figures
from .findings import findings_section
from .k_sweep_report import k_sweep, k_sweep_section
from .manifest import read_closure, read_manifest, write_manifest
from .markdown import certainty_section, nesting_section, overview
from .measured_savings import measured_savings_section
from .outputs import (
    FIGURES,
    K_SWEEP_CSV,
    MANIFEST,
    REPORT_MD,
    TABLE_CSV,
    TABLE_PARQUET,
    UNITS_CSV,
    write_frame,
    write_text,
)
from .replicate import agreement_lines, link_replicate, merge_lower, read_replicate
from .spec_types import StudySpec
from .store import COSIM_START, UnitRecord
from .table import study_table, units_table
from .walk_columns import walk_columns

__all__ = [
    "COSIM_COLUMNS",
    "COSIM_DISAGREEMENT_PCT",
    "EXCESS_DOMINANT",
    "EXCESS_EXPLAINED",
    "FIGURES",
    "FIGURE_FILES",
    "K_SWEEP_CSV",
    "MANIFEST",
    "MISSING",
    "RECHECK_FAILED",
    "REPORT_MD",
    "TABLE_COLUMNS",
    "TABLE_CSV",
    "TABLE_PARQUET",
    "UNITS_CSV",
    "figures",
    "k_sweep",
    "read_manifest",
    "report_dir",
    "saving_column",
    "saving_label",
    "study_table",
    "table_columns",
    "units_table",
    "walk_columns",
    "write_manifest",
    "write_report",
]


def write_report(spec: StudySpec, records: list[UnitRecord], out: str | Path) -> Path:
    """Write table.csv, table.parquet, units.csv, the figures and report.md under ``out``; returns report.md."""
    out = Path(out)
    replicate = read_replicate(out, spec)
    agreement: list[str] = []
    if replicate is not None:  # at each point, the lower of the two runs
        records, seeds = merge_lower(spec, records, replicate)
    table, best = study_table(spec, records)
    if replicate is not None:
        table = table.merge(seeds, on=["case", "speed"], how="left", validate="one_to_one")
        agreement = agreement_lines(seeds)
    write_frame(table, out / TABLE_CSV, "csv")
    write_frame(table, out / TABLE_PARQUET, "parquet")
    write_frame(units_table(records), out / UNITS_CSV, "csv")
    names = figures(spec, table, best, out, records)
    head = overview(spec, table, records, read_closure(out))
    lines = [head[0], *findings_section(spec, table), *head[1:]]  # the title, then what the table shows
    lines += agreement
    lines += certainty_section(table)
    lines += nesting_section(table)
    if spec.cosim is not None:
        walks = [r for r in records if r.key.start == COSIM_START]
        lines += cosim_section(spec, table, walks)
        lines += measured_savings_section(spec, table, walks)
    if spec.k_sweep is not None:
        sweep, sweep_figs = k_sweep(spec, best, out)
        names += sweep_figs
        lines += k_sweep_section(spec, sweep)
    lines += ["", "## Figures", ""]
    lines += [f"![{n}]({FIGURES}/{n})" for n in names]
    lines.append("")
    return write_text(out / REPORT_MD, "\n".join(lines))


def report_dir(out: str | Path, replicate: str | Path | None = None) -> Path:
    """``hydroid study report DIR``: rebuild the report of the study last run into ``DIR`` (with ``replicate``: first
    link that run of the study with another seed, :mod:`studies.study.replicate`)."""
    out = Path(out)
    spec, records = read_manifest(out)
    if replicate is not None:
        link_replicate(out, Path(replicate), spec)
    return write_report(spec, records, out)
