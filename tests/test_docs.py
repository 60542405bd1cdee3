"""The docs and the code's shape (issue #30): the README's Python runs, dates stay in git and in the benchmarks'
measurement records, and no module or function grows past what one reader takes in.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The user's guide stays short (issue #30: at most about 300 lines).
README_MAX_LINES = 300
#: No Python file over this many lines.
MODULE_MAX_LINES = 800
#: No function over this many lines without a comment above it saying why.
FUNCTION_MAX_LINES = 80
#: A calendar date: history belongs in the git log (benchmark records in ``benchmarks/*.md`` may carry theirs).
DATE = re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b")
PACKAGES = ("multibody", "cosim", "studies", "tests", "benchmarks", "fmus")
READMES = (
    "README.md",
    "studies/README.md",
    "fmus/README.md",
    *(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md")),
)


def _python_files() -> list[Path]:
    return sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py") if "build" not in p.parts)


def test_the_readmes_python_snippets_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every ```python block of the README and the docs runs as written, in a scratch directory (they save results
    under ``results/``)."""
    monkeypatch.chdir(tmp_path)
    blocks = []
    for name in ("README.md", *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md"))):
        text = (ROOT / name).read_text(encoding="utf-8")
        blocks += [(name, code) for code in re.findall(r"```python\n(.*?)```", text, flags=re.S)]
    assert blocks, "the README shows the Python API"
    for name, code in blocks:
        exec(compile(code, f"{name} snippet", "exec"), {"__name__": "__readme__"})


def test_the_example_study_script_runs_and_builds_its_table(tmp_path: Path) -> None:
    """``studies/examples/script.py``, the script users copy, end to end on small settings."""
    import importlib.util

    import pandas as pd

    spec = importlib.util.spec_from_file_location("example_script", ROOT / "studies" / "examples" / "script.py")
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "script"
    args = ["--quick", "--cases", "A", "C1", "--speeds", "0.4", "--actuator", "ideal", "--out", str(out)]
    assert script.main(args) == 0
    table = pd.read_csv(out / "table.csv")
    assert list(table["case"]) == ["A", "C1"] and (table["status"] == "optimal").all()
    assert (table["walk"] == "completed").all() and (table["walk_energy_per_metre"] > 0).all()
    assert (out / "energy.png").stat().st_size > 0


def test_no_dated_history_in_the_code_or_the_readmes() -> None:
    dated = []
    for path in [*_python_files(), *(ROOT / r for r in READMES)]:
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            if DATE.search(line):
                dated.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()[:100]}")
    assert not dated, "dates belong in the git log:\n" + "\n".join(dated)


def test_the_readme_is_a_short_guide() -> None:
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= README_MAX_LINES, len(lines)


def test_no_module_or_function_is_too_long_to_read() -> None:
    too_long = []
    for path in _python_files():
        text = path.read_text(encoding="utf-8")
        lines = text.splitlines()
        rel = path.relative_to(ROOT)
        if len(lines) > MODULE_MAX_LINES:
            too_long.append(f"{rel}: {len(lines)} lines")
        for node in ast.walk(ast.parse(text)):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            length = node.end_lineno - node.lineno + 1
            if length <= FUNCTION_MAX_LINES:
                continue
            first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
            above = lines[first - 2].strip() if first >= 2 else ""
            if not above.startswith("#"):
                too_long.append(f"{rel}:{node.lineno} {node.name}: {length} lines and no comment above saying why")
    assert not too_long, "\n".join(too_long)


def test_every_test_the_conftest_marks_slow_exists() -> None:
    """tests/conftest.py marks tests slow by name: a renamed or removed test must leave that list."""
    from tests.conftest import SLOW_FILES, SLOW_TESTS

    tests = ROOT / "tests"
    sources = "\n".join(p.read_text() for p in tests.glob("test_*.py"))
    assert [name for name in sorted(SLOW_TESTS) if f"def {name}(" not in sources] == []
    assert [name for name in sorted(SLOW_FILES) if not (tests / name).is_file()] == []
