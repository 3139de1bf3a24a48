"""A job's start-up pays for the standard library only: every ``fruitpipe STAGE ACTION`` builds
the parser of every stage and action before it runs one, so a numerical library imported at the
top of any action module would be loaded by every job (and by every ``--help``). Actions import
them inside ``run()``; benchmarks/startup.py times what start-up still costs."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = {"numpy", "pandas", "torch", "scipy", "pyarrow", "sklearn", "optuna", "matplotlib", "open3d"}


@pytest.mark.parametrize("argv", [["--help"], ["reid", "evaluate", "--help"]])
def test_the_cli_starts_without_numerical_libraries(argv):
    probe = (
        "import json, sys\n"
        "from fruitpipe.cli import main\n"
        "try:\n"
        f"    main({argv!r})\n"
        "except SystemExit as stop:\n"
        "    assert stop.code == 0, stop.code\n"
        "print(json.dumps(sorted(name.split('.')[0] for name in sys.modules)))"
    )
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    loaded = set(json.loads(proc.stdout.splitlines()[-1]))
    assert "fruitpipe" in loaded
    assert not loaded & HEAVY, sorted(loaded & HEAVY)
