"""Start-up cost of a job: ``fruitpipe STAGE ACTION --help`` per action, and Snakemake's parse.

    python benchmarks/startup.py [--repeats 5] [--skip-snakemake]

Every job of the workflow starts a ``fruitpipe`` process, which builds the parser of every
stage and action before it runs one, and every ``snakemake`` call parses the workflow and
builds the DAG before it starts a job. Prints the median wall time of ``python -c pass`` (the
floor any Python process pays), of ``fruitpipe --help`` and of each action's ``--help``, and
of ``snakemake -n --quiet`` on the demo config in an empty working directory, and what a step
that runs a network pays for torch and its deterministic kernels; next to each
command, the heavy libraries it loads at start (``-X importtime``; none is expected: actions
import them in ``run()``, so ``--help`` and a job's start pay only the standard library).
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN_DIR = Path(sys.executable).parent  # the environment's fruitpipe and snakemake
HEAVY = ("numpy", "pandas", "torch", "scipy", "pyarrow", "sklearn", "optuna", "matplotlib", "open3d")
# What a network step pays before its work: ours, and torch's own switch as the peer (it
# imports torch's compiler to set the compiler's flag too).
NETWORK_SETUP = {
    "configure_torch(1) (fruitpipe.torch_setup)": "from fruitpipe.torch_setup import configure_torch\n"
    "configure_torch(1)",
    "torch.use_deterministic_algorithms(True)": "import torch\ntorch.set_num_threads(1)\n"
    "torch.use_deterministic_algorithms(True)",
}


def actions() -> list[list[str]]:
    """``[stage]`` or ``[stage, action]`` of every command, as the CLI spells them."""
    from fruitpipe import commands

    found = []
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        stage = importlib.import_module(f"fruitpipe.commands.{info.name}")
        if not info.ispkg:
            found.append([stage.NAME])
            continue
        for action in sorted(pkgutil.iter_modules(stage.__path__), key=lambda m: m.name):
            if not action.name.startswith("_"):
                found.append([stage.NAME, importlib.import_module(f"{stage.__name__}.{action.name}").NAME])
    return found


def median_seconds(command: list[str], repeats: int) -> float:
    """Median wall time of ``repeats`` runs of ``command``; stops with its last output line if one fails."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        proc = subprocess.run(command, capture_output=True, text=True, check=False)
        times.append(time.perf_counter() - start)
        if proc.returncode != 0:
            last = (proc.stderr + proc.stdout).strip().splitlines()[-1:] or ["no output"]
            sys.exit(f"{' '.join(command)}: exit {proc.returncode}: {last[0]}")
    return statistics.median(times)


def heavy_imports(command: list[str]) -> list[str]:
    """The libraries of HEAVY that ``command`` (a Python program) imports, by ``-X importtime``."""
    env = dict(os.environ, PYTHONPROFILEIMPORTTIME="1")
    stderr = subprocess.run(command, env=env, check=True, capture_output=True, text=True).stderr
    loaded = {
        line.rsplit("|", 1)[-1].strip() for line in stderr.splitlines() if line.startswith("import time:")
    }
    return [name for name in HEAVY if name in loaded]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs per command (median reported)")
    parser.add_argument("--skip-snakemake", action="store_true", help="time only the CLI")
    args = parser.parse_args()

    fruitpipe = str(BIN_DIR / "fruitpipe")
    floor = median_seconds([sys.executable, "-c", "pass"], args.repeats)
    print(f"{'command':<42} {'median s':>9} {'- floor':>8}  heavy imports at start")
    print(f"{'python -c pass':<42} {floor:9.3f} {0:8.3f}")
    for words in [[], *actions()]:
        command = [fruitpipe, *words, "--help"]
        seconds = median_seconds(command, args.repeats)
        heavy = ", ".join(heavy_imports(command)) or "none"
        name = " ".join(["fruitpipe", *words, "--help"])
        print(f"{name:<42} {seconds:9.3f} {seconds - floor:8.3f}  {heavy}")
    torch_floor = median_seconds([sys.executable, "-c", "import torch"], args.repeats)
    print(f"{'python -c import torch':<42} {torch_floor:9.3f} {torch_floor - floor:8.3f}")
    for name, program in NETWORK_SETUP.items():
        seconds = median_seconds([sys.executable, "-c", program], args.repeats)
        extra = seconds - torch_floor
        print(f"{name:<42} {seconds:9.3f} {seconds - floor:8.3f}  ({extra:+.3f} s over import torch)")
    if args.skip_snakemake:
        return
    with tempfile.TemporaryDirectory() as workdir:
        command = [str(BIN_DIR / "snakemake"), "--snakefile", str(ROOT / "Snakefile"), "--directory", workdir]
        command += ["-n", "--quiet", "--config", f"sessions={ROOT / 'config' / 'sessions.tsv'}"]
        seconds = median_seconds(command, args.repeats)
    print(f"{'snakemake -n --quiet (demo config)':<42} {seconds:9.3f} {seconds - floor:8.3f}")


if __name__ == "__main__":
    main()
