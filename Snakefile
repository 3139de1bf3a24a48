# fruitpipe: weekly scans of a crop row -> tracked, measured fruit.
#
#   snakemake --cores 2 results/points/week1.parquet        one target
#   snakemake --cores 2 --config sessions=PATH               your own sessions sheet
#   snakemake --cores 2 --directory RUN --config sessions=ABSOLUTE_PATH   a separate run
#
# The base configuration is config/config.yaml beside this file (so --directory runs
# share it); --configfile and --config override its keys. Every output path is relative
# to the working directory. See docs/pipeline.md.
import shlex
import shutil
import sys
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.utils import min_version, validate

min_version("9.0")

# The jobs run `fruitpipe`: the one installed beside this Snakemake, put first on the jobs'
# PATH (so `.venv/bin/snakemake` works without activating the environment), else the one
# on PATH.
ENVIRONMENT_BIN = Path(sys.executable).parent
if (ENVIRONMENT_BIN / "fruitpipe").is_file():
    shell.prefix(f'set -euo pipefail; export PATH={shlex.quote(str(ENVIRONMENT_BIN))}:"$PATH"; ')
elif shutil.which("fruitpipe") is None:
    raise WorkflowError(
        "fruitpipe is not installed beside this snakemake nor on PATH: run .venv/bin/snakemake,"
        " or put the environment on PATH first (source .venv/bin/activate)"
    )


from fruitpipe.overrides import typed_overrides  # once fruitpipe is known to be installed


configfile: Path(workflow.snakefile).parent / "config" / "config.yaml"


# Nested --config values arrive as strings (fruitpipe/overrides.py).
typed_overrides(config)
validate(config, "src/fruitpipe/schemas/config.schema.yaml")


report: "workflow/report/workflow.rst"


# rules/common.smk and rules/common_<stage>.smk hold Python only (input functions, settings,
# each stage's <stage>_targets()); the other files hold the rules of one stage each, in
# pipeline order, so a rule may refer to the rules of earlier stages (rules.NAME).


include: "rules/common.smk"
include: "rules/common_register.smk"
include: "rules/common_segment.smk"
include: "rules/common_reid.smk"
include: "rules/common_matcher.smk"
include: "rules/common_growth.smk"
include: "rules/common_report.smk"
include: "rules/common_models.smk"
include: "rules/common_pretrain.smk"
include: "rules/synth.smk"
include: "rules/ingest.smk"
include: "rules/register.smk"
include: "rules/segment.smk"
include: "rules/reid.smk"
include: "rules/matcher.smk"
include: "rules/growth.smk"
include: "rules/report.smk"
include: "rules/pretrain.smk"


rule all:
    """Every end product of every stage (all_targets() in rules/common.smk)."""
    default_target: True
    input:
        all_targets(),
