"""The manifest of a study's output directory (``manifest.json``): the study file's text, the stored units that make
up the study as last run, how that run went and its nesting closure. ``hydroid study report DIR`` rebuilds the
report from it alone."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

from multibody.errors import InputError, StoreError

from .outputs import MANIFEST, write_text
from .spec import load_study
from .spec_types import StudySpec
from .store import ResultStore, UnitRecord, damaged_record, read_json


def write_manifest(
    spec: StudySpec, out: Path, records: list[UnitRecord], run: dict | None = None, closure: dict | None = None
) -> Path:
    """Record which stored units make up the study as last run (``report DIR`` reads it), how the
    last run went (``run``: workers, wall time, units computed and reused) and its nesting closure
    (``closure``: :attr:`studies.study.runner.RunSummary.closure`). A run that reused every unit keeps the record of
    the run that computed them."""
    previous = _previous_run(out)
    if run is not None and not run.get("computed") and previous.get("computed"):
        run = {**previous, "later_runs_reused_everything": True}
    data = {
        "study": spec.name,
        "study_file": str(spec.path.resolve()),
        "study_text": spec.text or spec.path.read_text(encoding="utf-8"),
        "variant": spec.variant,
        "seed": spec.seed,
        "units": [str(r.path.relative_to(out)) for r in records],
        "run": run or {},
        "nesting_closure": closure,
    }
    return write_text(out / MANIFEST, json.dumps(data, indent=2))


def refuse_another_run(out: Path, spec: StudySpec) -> None:
    """A store holds the runs of one study, variant and seed: an :class:`~multibody.errors.InputError` for a run of
    another into it, which would replace that run's manifest and report and, with another seed, pool the two seeds'
    units into one best (a replicate goes into its own ``--out``, :mod:`studies.study.replicate`). A changed file of
    the same study resumes and extends its run. A manifest that cannot be read is left to :func:`write_manifest`;
    without one (a first run that did not finish) a stored search unit of this study gives its seed."""
    data = _store_identity(out, spec)
    if data is None:
        return
    mine = {"study": spec.name, "variant": spec.variant, "seed": spec.seed}
    differ = [
        f"{key} {data[key]!r} (this run: {value!r})" for key, value in mine.items() if data.get(key, value) != value
    ]
    if differ:
        raise InputError(
            f"study run --out {out}: holds the run of another study, variant or seed: {'; '.join(differ)}; give "
            "another --out (a replicate with another --seed goes into its own folder)"
        )


def _store_identity(out: Path, spec: StudySpec) -> dict | None:
    """What ``out`` holds: its manifest's study, variant and seed, else the seed of one stored search unit of
    ``spec``'s study (None when neither can be read)."""
    if (out / MANIFEST).is_file():
        try:
            data = read_json(out / MANIFEST)
        except StoreError:
            return None
        return data if isinstance(data, dict) else None
    for path in (out / "units" / spec.name).glob("*/*/s[0-9]*/unit.json"):  # a cold search unit: start ≥ 0
        try:
            seed = read_json(path)["inputs"]["settings"]["seed"]
        except (StoreError, KeyError, TypeError):
            continue
        return {"seed": seed}
    return None


def _previous_run(out: Path) -> dict:
    """The ``run`` of the manifest ``out`` holds ({} when there is none; one that cannot be read is rewritten, with a
    warning that names it: the manifest is the run's own, rebuilt from the store)."""
    if not (out / MANIFEST).is_file():
        return {}
    try:
        run = read_json(out / MANIFEST).get("run", {})
    except (StoreError, AttributeError) as exc:
        print(f"hydroid: warning: {exc}; it is written again", file=sys.stderr)
        return {}
    return run if isinstance(run, dict) else {}


def read_manifest(out: Path) -> tuple[StudySpec, list[UnitRecord]]:
    """The study and its unit records from ``out/manifest.json`` (its study text is written to ``out/study.toml`` and
    read from there); a :class:`~multibody.errors.StoreError` when the manifest is missing or cannot be read. A unit it
    lists that is missing or cannot be read is a :attr:`~studies.study.store.UnitStatus.DAMAGED` record (the report
    shows it so)."""
    path = out / MANIFEST
    if not path.is_file():
        raise StoreError(f"{out}: no {MANIFEST}; run `hydroid study run FILE --out {out}` first")
    data = read_json(path)
    try:
        study_text, units, variant = data["study_text"], data["units"], data.get("variant", "full")
        if not (isinstance(study_text, str) and isinstance(units, list) and all(isinstance(u, str) for u in units)):
            raise TypeError("study_text must be a string and units a list of paths")
    except (KeyError, TypeError, AttributeError) as exc:
        raise StoreError(f"{path}: not a study manifest ({type(exc).__name__}: {exc})") from None
    spec = load_study(write_text(out / "study.toml", study_text))
    if variant == "reduced":
        spec = spec.reduced()
    if isinstance(data.get("seed"), int) and data["seed"] != spec.seed:  # run with ``study run --seed``
        spec = dataclasses.replace(spec, seed=data["seed"])
    records = []
    for rel in units:
        rec = ResultStore.read_unit(out / rel)
        if rec is None:
            rec = damaged_record(out / rel, f"{out / rel}: listed in {MANIFEST}, missing from the store")
        records.append(rec)
    return spec, records


def read_closure(out: Path) -> dict | None:
    """The nesting closure of the study's last run, from its manifest (None: not recorded, or turned off)."""
    path = out / MANIFEST
    if not path.is_file():
        return None
    return read_json(path).get("nesting_closure")
