"""Compare the products of two workflow runs: ``python scripts/compare_runs.py RUN_A RUN_B``.

A refactor must leave every product unchanged. Both runs' ``results/`` are compared file by
file as the tests compare two runs (tests/conftest.py, ``workflow_products``): bytes, but the
run records (logs, benchmarks, Optuna studies), a model's training time and an E57 file's GUID
left out. Prints each file that differs or exists in one run only; exits 1 if any does.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from conftest import workflow_products  # noqa: E402


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.splitlines()[0], file=sys.stderr)
        return 2
    first, second = (workflow_products(Path(run)) for run in argv)
    differing = sorted(name for name in first.keys() & second.keys() if first[name] != second[name])
    for name in differing:
        print(f"differs: {name}")
    for name in sorted(first.keys() - second.keys()):
        print(f"only in {argv[0]}: {name}")
    for name in sorted(second.keys() - first.keys()):
        print(f"only in {argv[1]}: {name}")
    same = len(first.keys() & second.keys()) - len(differing)
    alone = first.keys() ^ second.keys()
    print(f"{same} files identical, {len(differing)} differ, {len(alone)} in one run only")
    return 1 if differing or alone else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
