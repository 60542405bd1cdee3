"""Benchmark: one study run twice with different seeds; at how many points do the two runs' optima agree?

Run the study twice, the second time with another ``[study] seed`` (a copy of the file), then compare their tables::

    .venv/bin/hydroid study run studies/examples/chapter5_gait2.toml --out results/seed0
    sed 's/^seed = 0/seed = 1/' studies/examples/chapter5_gait2.toml > /tmp/seed1.toml
    .venv/bin/hydroid study run /tmp/seed1.toml --out results/seed1
    .venv/bin/python benchmarks/seed_agreement.py results/seed0 results/seed1

Prints the points optimal in both, how many agree within 0.5 % (the goal of the global search), the largest
disagreement, and every point that differs in status or by more than 0.5 %.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

#: Two optima agree when their objective values differ by at most this, relative to the lower one.
AGREEMENT = 0.005


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    first, second = (pd.read_csv(Path(a) / "table.csv") for a in argv)
    both = first.merge(second, on=["case", "speed"], suffixes=("_a", "_b"))
    ok = both[(both.status_a == "optimal") & (both.status_b == "optimal")]
    low = ok[["objective_value_a", "objective_value_b"]].min(axis=1)
    gap = (ok.objective_value_a - ok.objective_value_b).abs() / low
    agree = int((gap <= AGREEMENT).sum())
    differ = int((both.status_a != both.status_b).sum())
    print(f"{len(both)} points; optimal in both runs: {len(ok)}; status differs at {differ}")
    print(f"agree within {100 * AGREEMENT:g} %: {agree} of {len(ok)}; largest disagreement {100 * gap.max():.3g} %")
    for r, g in zip(ok.itertuples(index=False), gap, strict=True):
        if g > AGREEMENT:
            print(f"  {r.case} at {r.speed:g} m/s: {r.objective_value_a:.6g} against {r.objective_value_b:.6g}")
    for r in both[both.status_a != both.status_b].itertuples(index=False):
        print(f"  {r.case} at {r.speed:g} m/s: {r.status_a} against {r.status_b}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
