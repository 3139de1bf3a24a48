"""The config section ``synth`` reaches ``fruitpipe synth``: the schema names every generator
parameter, and a family member set in the config is the season the workflow's job writes."""

from __future__ import annotations

import datetime
import json
import shlex
from dataclasses import fields

from conftest import read_sheet, run_snakemake, write_config

from fruitpipe.cli import main
from fruitpipe.settings import config_schema
from fruitpipe.synth import SynthParams, generate_season
from fruitpipe.synth.family import draw_params, member_params
from fruitpipe.synth.writers import truth_record

MEMBER, ROLE = 300001, "test"
FORMATS = ("e57", "ply", "las", "laz")


def test_the_overrides_the_schema_allows_are_the_generator_parameters():
    allowed = config_schema()["properties"]["synth"]["properties"]["overrides"]["propertyNames"]["enum"]
    assert allowed == [f.name for f in fields(SynthParams)]


def member_sheet(n_sessions: int) -> str:
    """The sheet of the member's files under results/tiny (E57 scans with sidecar labels)."""
    lines = ["session\tdate\tscan\tlabels\trole"]
    for week in range(1, n_sessions + 1):
        scan = f"results/tiny/week{week}.{FORMATS[(week - 1) % len(FORMATS)]}"
        labels = f"results/tiny/week{week}.labels.parquet" if scan.endswith(".e57") else "embedded"
        date = datetime.date(2026, 3, 2) + datetime.timedelta(weeks=week - 1)
        lines.append(f"week{week}\t{date.isoformat()}\t{scan}\t{labels}\ttest")
    return "\n".join(lines) + "\n"


def test_a_family_member_in_the_config_is_what_the_synth_job_writes(tmp_path, monkeypatch):
    n_sessions = draw_params(MEMBER, ROLE, "tiny").n_sessions
    sheet = tmp_path / "sessions.tsv"
    sheet.write_text(member_sheet(n_sessions))
    synth = {"preset": "tiny", "out_dir": "results/tiny", "family_member": MEMBER, "family_role": ROLE}
    auto = dict.fromkeys(["segmenter", "classical", "matcher", "nn"], "auto")  # the sheet has no labels
    write_config(tmp_path, sheet, synth=synth, models=auto)
    output = run_snakemake(tmp_path, "--dry-run", "--printshellcmds", f"results/tiny/week{n_sessions}.las")
    commands = [
        line for line in output.stdout.splitlines() if line.startswith("Shell command: fruitpipe synth ")
    ]
    assert len(commands) == 1, output.stdout
    words = shlex.split(commands[0].split(": ", 1)[1].split(" 2> ")[0])
    assert "--seed" not in words  # a member's seed is its name
    settings = json.loads(words[words.index("--settings") + 1])
    assert settings["synth"] | {"overrides": {}} == synth | {"overrides": {}}

    # the job's command line, run here: that member's season, every file the sheet names
    monkeypatch.chdir(tmp_path)
    assert main([*words[1:], "--sheet", "written.tsv"]) == 0
    written = read_sheet(tmp_path / "written.tsv")
    assert written[["session", "scan", "labels"]].equals(read_sheet(sheet)[["session", "scan", "labels"]])
    season = generate_season(*member_params(str(MEMBER), ROLE, "tiny"))
    for session in season.sessions:
        truth = json.loads((tmp_path / "results/tiny" / f"{session.name}.truth.json").read_text())
        assert truth == json.loads(json.dumps(truth_record(session))), session.name
