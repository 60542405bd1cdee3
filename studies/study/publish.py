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

from multibody.errors import StoreError
from studies._git import git_commit

from .outputs import FIGURES, K_SWEEP_CSV, MANIFEST, REPORT_MD, TABLE_CSV
from .store import read_json

RESULTS_CSV = "results.csv"
PROVENANCE = "provenance.json"


def publish(out: str | Path, dest: str | Path) -> Path:
    """Copy the report of the study run in ``out`` into ``dest`` (replaced whole); returns ``dest``."""
    out, dest = Path(out), Path(dest)
    manifest = read_json(out / MANIFEST)
    if not (out / REPORT_MD).is_file():
        raise StoreError(f"{out}: no {REPORT_MD}; run `hydroid study report {out}` first")
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / FIGURES).mkdir(parents=True)
    shutil.copy2(out / REPORT_MD, tmp / REPORT_MD)
    shutil.copy2(out / TABLE_CSV, tmp / RESULTS_CSV)
    if (out / K_SWEEP_CSV).is_file():
        shutil.copy2(out / K_SWEEP_CSV, tmp / K_SWEEP_CSV)
    for png in sorted([*(out / FIGURES).glob("*.png"), *(out / FIGURES).glob("*.gif")]):
        shutil.copy2(png, tmp / FIGURES / png.name)
    made_by, walked_by = set(), set()
    for rel in manifest["units"]:
        result = out / rel / "result.json"
        if result.is_file():
            made_by.add(read_json(result).get("provenance", {}).get("git_commit", "unknown"))
        elif (out / rel / "summary.json").is_file():  # a walk
            walked_by.add(read_json(out / rel / "unit.json")["inputs"].get("git_commit", "unknown"))
    provenance = {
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
    (tmp / PROVENANCE).write_text(json.dumps(provenance, indent=2) + "\n")
    run = provenance["run"]
    how = ""
    if run.get("wall_time_s") is not None and run.get("computed"):
        how = f"; last run: {run.get('workers')} worker(s) on {run.get('cores')} cores, {run['wall_time_s']:.0f} s wall"
        how += f" ({run.get('computed')} units computed, {run.get('reused')} from the store)"
    with (tmp / REPORT_MD).open("a", encoding="utf-8") as f:
        f.write(
            f"\n## Provenance\n\nStudy file `studies/thesis/{provenance['study_file']}` ({provenance['variant']}); "
            f"optimisations computed by commit {', '.join(f'`{c}`' for c in provenance['results_git_commits'])}; "
            + (f"walks by {', '.join(f'`{c}`' for c in provenance['walks_git_commits'])}; " if walked_by else "")
            + f"report by commit `{provenance['git_commit']}`; published {provenance['published_utc']}{how}. "
            f"The tidy table is `{RESULTS_CSV}`; `{PROVENANCE}` holds the study text.\n"
        )
    if dest.exists():
        shutil.rmtree(dest)
    tmp.rename(dest)
    return dest
