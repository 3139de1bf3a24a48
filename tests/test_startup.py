"""A job's start-up pays for the standard library only: every ``fruitpipe STAGE ACTION`` builds
the parser of every stage and action before it runs one, so a numerical library imported at the
top of any action module would be loaded by every job (and by every ``--help``). Actions import
them inside ``run()``; benchmarks/startup.py times what start-up still costs. A step that runs
a network sets torch's deterministic kernels without loading torch's compiler."""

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


def test_deterministic_torch_without_loading_the_compiler():
    # No step compiles; importing torch's compiler to set its flag cost seconds per job.
    probe = (
        "import json, sys\n"
        "from fruitpipe.torch_setup import configure_torch\n"
        "configure_torch(2)\n"
        "import torch\n"
        "print(json.dumps([torch.are_deterministic_algorithms_enabled(), torch.get_num_threads(),\n"
        "                  sorted(m for m in ('torch._inductor', 'torch._dynamo') if m in sys.modules)]))"
    )
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert json.loads(proc.stdout.splitlines()[-1]) == [True, 2, []]
