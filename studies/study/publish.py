"""Publishing a study's report into the repository: ``studies/reports/<study>/`` (issue #9).

What is committed: ``report.md``, its PNG figures, the tidy table as ``results.csv`` (plus
``k_sweep.csv`` for gait 3's preliminary study), and ``provenance.json``: the study file's text, the
git commits of the code that computed the optimisations (each result records its own) and of the
code that wrote the report, the run (workers, wall time) and the date. The results
store itself stays out of the repository. ``tests/test_thesis_studies.py`` re-reads every
published report and validates it against the current study files and table format.
"""

from __future__ import annotations

import json
import shutil
from datetime import UTC, datetime
from pathlib import Path

from multibody.errors import InputError, StoreError
from studies._git import git_commit
from studies.output_guard import PUBLISH, check_output, remove_stale, staged, written_files

from .outputs import FIGURES, K_SWEEP_CSV, MANIFEST, REPORT_MD, TABLE_CSV
from .replicate import linked_store
from .store import read_json

RESULTS_CSV = "results.csv"
PROVENANCE = "provenance.json"


def publish(out: str | Path, dest: str | Path) -> Path:
    """Copy the report of the study run in ``out`` into ``dest``; returns ``dest``.

    ``dest`` is checked first (:func:`studies.output_guard.check_output`): it must be new, empty, or an earlier
    publish holding nothing but a publish's files, and it may not be the study's own output directory, inside it or
    around it. The files are staged and renamed into place one by one; of the earlier publish's files (listed in its
    ``provenance.json``) those this one no longer has are removed, nothing else."""
    out, dest = Path(out), Path(dest)
    refuse_own_store(out, dest)
    check_output(dest, PUBLISH)
    manifest = read_json(out / MANIFEST)
    if not isinstance(manifest, dict):
        raise StoreError(f"{out / MANIFEST}: not a study manifest")
    if not (out / REPORT_MD).is_file():
        raise StoreError(f"{out}: no {REPORT_MD}; run `hydroid study report {out}` first")
    previous = _previous_files(dest)
    with staged(dest) as tmp:
        _write_publication(out, tmp, manifest)
        current = written_files(tmp)
    remove_stale(dest, previous, current, PUBLISH)
    return dest


def refuse_own_store(out: Path, dest: Path) -> None:
    """An InputError when ``dest`` is the study's output directory ``out``, lies inside it or holds it."""
    a, b = out.resolve(), dest.resolve()
    if a == b or a in b.parents or b in a.parents:
        raise InputError(
            f"study report --publish {dest}: that is the study's own output directory {out} (or inside or around "
            "it); publish into another folder, e.g. studies/reports/<study>"
        )


def _previous_files(dest: Path) -> list[str]:
    """The files an earlier publish wrote into ``dest`` (its provenance's ``files``; for one that did not list them,
    every file of a publish's names, which :func:`check_output` has found to be all there is)."""
    path = dest / PROVENANCE
    if not path.is_file():
        return []
    try:
        listed = json.loads(path.read_text(encoding="utf-8")).get("files")
    except (OSError, ValueError, AttributeError):
        listed = None
    if isinstance(listed, list) and all(isinstance(f, str) for f in listed):
        return listed
    return written_files(dest)


def _write_publication(out: Path, tmp: Path, manifest: dict) -> None:
    """The publication's files, written into the staging folder ``tmp``."""
    (tmp / FIGURES).mkdir()
    shutil.copy2(out / REPORT_MD, tmp / REPORT_MD)
    shutil.copy2(out / TABLE_CSV, tmp / RESULTS_CSV)
    if (out / K_SWEEP_CSV).is_file():
        shutil.copy2(out / K_SWEEP_CSV, tmp / K_SWEEP_CSV)
    for figure in sorted([*(out / FIGURES).glob("*.png"), *(out / FIGURES).glob("*.gif")]):
        shutil.copy2(figure, tmp / FIGURES / figure.name)
    provenance = _provenance(out, manifest)
    files = sorted([*written_files(tmp), PROVENANCE])
    (tmp / PROVENANCE).write_text(json.dumps({**provenance, "files": files}, indent=2) + "\n")
    run = provenance["run"]
    how = ""
    if run.get("wall_time_s") is not None and run.get("computed"):
        how = f"; last run: {run.get('workers')} worker(s) on {run.get('cores')} cores, {run['wall_time_s']:.0f} s wall"
        how += f" ({run.get('computed')} units computed, {run.get('reused')} from the store)"
    walked = provenance["walks_git_commits"]
    with (tmp / REPORT_MD).open("a", encoding="utf-8") as f:
        f.write(
            f"\n## Provenance\n\nStudy file `studies/thesis/{provenance['study_file']}` ({provenance['variant']}); "
            f"optimisations computed by commit {', '.join(f'`{c}`' for c in provenance['results_git_commits'])}; "
            + (f"walks by {', '.join(f'`{c}`' for c in walked)}; " if walked else "")
            + f"report by commit `{provenance['git_commit']}`; published {provenance['published_utc']}{how}. "
            f"The tidy table is `{RESULTS_CSV}`; `{PROVENANCE}` holds the study text.\n"
        )


def _commits(store: Path, manifest: dict) -> tuple[set[str], set[str]]:
    """The commits that computed the optimisations and the walks a study manifest lists."""
    made_by, walked_by = set(), set()
    for rel in manifest["units"]:
        result = store / rel / "result.json"
        if result.is_file():
            made_by.add(read_json(result).get("provenance", {}).get("git_commit", "unknown"))
        elif (store / rel / "summary.json").is_file():  # a walk
            walked_by.add(read_json(store / rel / "unit.json")["inputs"].get("git_commit", "unknown"))
    return made_by, walked_by


def _provenance(out: Path, manifest: dict) -> dict:
    """``provenance.json``: the study, its text, the commits that computed its units (and its replicate's, whose rows
    the report may publish: :mod:`studies.study.replicate`) and wrote the report, the run."""
    try:
        made_by, walked_by = _commits(out, manifest)
        other = linked_store(out)
        if other is not None:
            made, walked = _commits(other, read_json(other / MANIFEST))
            made_by |= made
            walked_by |= walked
        return {
            "study": manifest["study"],
            "variant": manifest.get("variant", "full"),
            "study_file": Path(manifest["study_file"]).name,
            "study_text": manifest["study_text"],
            "git_commit": git_commit(),
            "results_git_commits": sorted(made_by),
            "walks_git_commits": sorted(walked_by),
            "published_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "run": manifest.get("run", {}),
        }
    except (KeyError, TypeError, AttributeError) as exc:
        raise StoreError(f"{out}: the manifest or a unit it lists is not what a study run writes ({exc!r})") from None
