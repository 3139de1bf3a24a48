"""The README and the docs say what the code does: every command they show runs as written.

Shell blocks (```sh / ```bash) of README.md, config/README.md and docs/*.md are read line by
line (a trailing backslash continues a line). A ``snakemake ...`` line runs as a dry run
(``--dry-run`` added after the word ``snakemake``) in a working directory laid out like the
repository: the Snakefile, rules/ and workflow/ linked, config/ with the demo's config.yaml
and sessions sheet, and ``row7/sessions.tsv``, the tiny season's sheet, for the examples of
"your own scans". A ``fruitpipe ...`` line must parse with the CLI's own parser. A block whose
previous line is ``<!-- not run: REASON -->`` is left out. Relative links must resolve, anchors
included, and the rule graph in docs/results.md must be the one its regeneration command prints.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from conftest import BIN_DIR, REPO

PAGES = [REPO / "README.md", REPO / "config" / "README.md", *sorted((REPO / "docs").glob("*.md"))]
SHELL_LANGUAGES = {"sh", "bash", "shell", "console"}
NOT_RUN = re.compile(r"^<!--\s*not run:.+-->$")
README_MAX_LINES = 250


def fenced_blocks(path: Path) -> list[tuple[int, str, list[str], bool]]:
    """(first line number, language, lines, marked not run) of every fenced block."""
    blocks, lines = [], path.read_text().splitlines()
    number = 0
    while number < len(lines):
        opening = re.match(r"^```(\S*)", lines[number])
        if not opening:
            number += 1
            continue
        previous = next((line for line in reversed(lines[:number]) if line.strip()), "")
        end = next(n for n in range(number + 1, len(lines)) if lines[n].startswith("```"))
        blocks.append(
            (number + 2, opening.group(1), lines[number + 1 : end], bool(NOT_RUN.match(previous.strip())))
        )
        number = end + 1
    return blocks


def documented_commands() -> list[tuple[str, str, str]]:
    """(where, tool, command line) of every snakemake/fruitpipe line in a shell block, once each."""
    found, seen = [], set()
    for page in PAGES:
        for first, language, lines, not_run in fenced_blocks(page):
            if language not in SHELL_LANGUAGES or not_run:
                continue
            logical, start = "", first
            for offset, line in enumerate(lines):
                if not logical:
                    start = first + offset
                logical += line.rstrip().removesuffix("\\")
                if line.rstrip().endswith("\\"):
                    continue
                words = shlex.split(logical, comments=True)
                if words and words[0] in ("snakemake", "fruitpipe") and tuple(words) not in seen:
                    seen.add(tuple(words))
                    found.append((f"{page.relative_to(REPO)}:{start}", words[0], logical.strip()))
                logical = ""
    return found


COMMANDS = documented_commands()


@pytest.fixture(scope="module")
def docs_workdir(tmp_path_factory: pytest.TempPathFactory, tiny_season: Path) -> Path:
    """A working directory laid out like the repository, with the demo's config and sheet."""
    workdir = tmp_path_factory.mktemp("docs")
    for name in ("Snakefile", "rules", "workflow", "src"):
        (workdir / name).symlink_to(REPO / name)
    (workdir / "config").mkdir()
    (workdir / "config" / "config.yaml").symlink_to(REPO / "config" / "config.yaml")
    shutil.copy(REPO / "config" / "sessions.tsv", workdir / "config" / "sessions.tsv")
    (workdir / "row7").mkdir()
    shutil.copy(tiny_season / "sessions.tsv", workdir / "row7" / "sessions.tsv")
    return workdir


def run_shell(command: str, workdir: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PATH=f"{BIN_DIR}{os.pathsep}{os.environ.get('PATH', '')}")
    return subprocess.run(
        ["bash", "-o", "pipefail", "-c", command],
        cwd=workdir,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_readme_is_short() -> None:
    lines = (REPO / "README.md").read_text().splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines"


def test_docs_show_commands() -> None:
    tools = {tool for _, tool, _ in COMMANDS}
    assert tools == {"snakemake", "fruitpipe"}, COMMANDS


SNAKEMAKE_COMMANDS = [c for _, tool, c in COMMANDS if tool == "snakemake"]


@pytest.fixture(scope="module")
def dry_runs(docs_workdir: Path) -> dict[str, subprocess.CompletedProcess]:
    """Every documented snakemake command as a dry run, two at a time (each is mostly one core)."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        runs = pool.map(
            lambda command: run_shell(command.replace("snakemake", "snakemake --dry-run", 1), docs_workdir),
            SNAKEMAKE_COMMANDS,
        )
        return dict(zip(SNAKEMAKE_COMMANDS, runs))


@pytest.mark.parametrize(
    "command", SNAKEMAKE_COMMANDS, ids=[w for w, tool, _ in COMMANDS if tool == "snakemake"]
)
def test_snakemake_command_dry_runs(command: str, dry_runs: dict[str, subprocess.CompletedProcess]) -> None:
    proc = dry_runs[command]
    assert proc.returncode == 0, f"{command}\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"


@pytest.mark.parametrize(
    "command",
    [c for _, tool, c in COMMANDS if tool == "fruitpipe"],
    ids=[w for w, tool, _ in COMMANDS if tool == "fruitpipe"],
)
def test_fruitpipe_command_parses(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    from fruitpipe.cli import build_parser

    try:
        build_parser().parse_args(shlex.split(command, comments=True)[1:])
    except SystemExit as exit_:
        pytest.fail(f"{command}\nexit {exit_.code}: {capsys.readouterr().err}")


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces as hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    inside_fence, found = False, set()
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            inside_fence = not inside_fence
        elif not inside_fence and (heading := re.match(r"^#+\s+(.*)", line)):
            found.add(slug(heading.group(1)))
    return found


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(REPO)) for p in PAGES])
def test_relative_links_resolve(page: Path) -> None:
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"^[a-z]+:", target):
            continue
        file_part, _, anchor = target.partition("#")
        linked = (page.parent / file_part).resolve() if file_part else page
        missing_anchor = anchor and linked.suffix == ".md" and anchor not in anchors(linked)
        if not linked.exists() or missing_anchor:
            broken.append(target)
    assert not broken, f"{page.relative_to(REPO)}: {broken}"


def rule_edges(mermaid: str) -> set[tuple[str, str]]:
    """(from rule, to rule) of a mermaid rule graph written by snakemake --rulegraph mermaid-js."""
    names = dict(re.findall(r"^\s*(id\d+)\[(\w+)\]", mermaid, flags=re.M))
    return {(names[a], names[b]) for a, b in re.findall(r"^\s*(id\d+) --> (id\d+)", mermaid, flags=re.M)}


def test_rule_graph_is_current(dry_runs: dict[str, subprocess.CompletedProcess]) -> None:
    regenerate = next(c for c in dry_runs if "--rulegraph mermaid-js" in c)
    proc = dry_runs[regenerate]
    assert proc.returncode == 0, proc.stderr[-4000:]
    page = (REPO / "docs" / "results.md").read_text()
    documented = re.search(r"```mermaid\n(.*?)```", page, flags=re.S).group(1)
    assert rule_edges(documented) == rule_edges(proc.stdout), f"docs/results.md: regenerate with {regenerate}"
    rules = {rule for edge in rule_edges(proc.stdout) for rule in edge} - {"all"}
    table = page.split("## Rule graph")[0]
    assert not [rule for rule in sorted(rules) if f"`{rule}`" not in table], "docs/results.md: rule missing"


def test_synth_page_documents_every_parameter() -> None:
    from dataclasses import fields

    from fruitpipe.synth.params import SynthParams

    page = (REPO / "docs" / "synth.md").read_text()
    assert not [f.name for f in fields(SynthParams) if f"| `{f.name}` |" not in page]
