# Shared Python for every file in rules/: the sessions sheet and the input functions.
#
# Names the stage files rely on (keep them stable):
#   SESSIONS                   DataFrame indexed by session id, sorted by date; text columns
#                              date (ISO), scan, labels, role, transform ("" when empty),
#                              units (m, cm or mm; m when empty), plus any extra columns of
#                              the sheet. Paths are as relative to the
#                              working directory as the sheet wrote them (normalised).
#   all_targets()              what `all` builds: stage_targets() and the report's figures.
#   stage_targets()            end products of the stages before the report, gathered from
#                              the <stage>_targets() function of each rules/common_<stage>.smk.
#   TRAINING_GPUS              the `gpu` resource of training rules (config cluster.training_gpus).
#   scan_file(wildcards)       the session's scan, wrapped in ancient() unless synth writes it.
#   labels_inputs(wildcards)   [] or [the sidecar labels file], for input:.
#   labels_args(wildcards)     "", "--labels embedded" or "--labels PATH", for params:.
#   is_labelled(session)       whether the session has ground truth.
#   require_labels(target)     stop (WorkflowError) when the sheet has no labelled session.
#   sessions_with_role(*roles) ids with one of the roles ("" = no role), in date order.
#   previous_session(session)  the session before it in date order, or None.
#   evaluated_sessions()       labelled test sessions whose predecessor is labelled too.
#   training_pairs(*roles)     consecutive (previous, current) labelled pairs whose roles
#                              are both in roles (default train, val), in date order.
#   code_of(command)           the source files an action runs, as tracked inputs: the import
#                              closure of the entry point and of the action module (e.g.
#                              "commands/reid/describe.py", with its stage package), so a code
#                              change re-runs exactly the jobs whose action imports the changed file.
#   synth_outputs(column)      the sheet's scan or labels files under the synth out_dir.
#   step_settings(*keys)       the config sections a step reads ("baselines.riccardi"), as the
#                              JSON of its --settings (config layout; the Snakefile's validate
#                              has filled every default, the step checks them again).
# wildcard_constraints restricts {session} to the sheet's ids.
#
# The sheet is checked here, when the workflow is parsed, so a bad row stops the run
# before any job starts; every message names the sheet, the line and the session.

import ast
import csv
import datetime
import functools
import json
import os
import re
import shlex
from pathlib import Path

import pandas as pd
from snakemake.exceptions import WorkflowError
from snakemake.utils import validate

REPO_DIR = Path(workflow.snakefile).resolve().parent.parent  # this file is rules/common.smk
SCHEMA_DIR = REPO_DIR / "src" / "fruitpipe" / "schemas"
PACKAGE_DIR = REPO_DIR / "src" / "fruitpipe"
SHEET_COLUMNS = ["session", "date", "scan", "labels", "role", "transform", "units"]
PATH_COLUMNS = {"scan": "scan file", "labels": "labels file", "transform": "transform file"}
NOT_PATHS = {"", "embedded", "icp"}


def _sheet_rows(sheet):
    """(line number, record) for every non-blank data line of the tab-separated sheet."""
    if not os.path.isfile(sheet):
        raise WorkflowError(f"{sheet}: sessions sheet not found (config key 'sessions')")
    with open(sheet, newline="", encoding="utf-8") as handle:
        reader = csv.reader(handle, delimiter="\t")
        lines = [(reader.line_num, row) for row in reader if any(cell.strip() for cell in row)]
    if not lines:
        raise WorkflowError(f"{sheet}: empty sessions sheet (expected a header line)")
    header = [cell.strip() for cell in lines[0][1]]
    rows = []
    for number, row in lines[1:]:
        if len(row) != len(header):
            raise WorkflowError(
                f"{sheet}, line {number}: {len(row)} tab-separated fields, the header has {len(header)}")
        rows.append((number, dict(zip(header, (cell.strip() for cell in row)))))
    if not rows:
        raise WorkflowError(f"{sheet}: no sessions (only a header line)")
    return rows


def _row_problem(record, synth_dir):
    """What is wrong with one row on its own (schema, calendar, files), or None."""
    try:
        validate(record, str(SCHEMA_DIR / "sessions.schema.yaml"))
    except WorkflowError as error:
        cause = error.__context__
        field = str(cause.path[0]) if getattr(cause, "path", None) else ""
        message = getattr(cause, "message", str(error))
        return f"{field}: {message}" if field else message
    try:
        datetime.date.fromisoformat(record["date"])
    except ValueError:
        return f"date: {record['date']!r} is not a calendar date (YYYY-MM-DD)"
    if record["scan"].lower().endswith(".e57") and record["units"] not in ("", "m"):
        return (f"units: {record['units']!r} cannot apply to an E57 scan, whose coordinates are"
                " metres by the E57 standard (leave units empty or m)")
    for column, what in PATH_COLUMNS.items():
        path = record[column]
        if path not in NOT_PATHS and not os.path.exists(path) and not _under(path, synth_dir):
            return f"{column}: {what} {path} not found (relative to {os.getcwd()})"
    return None


def _under(path, folder):
    """Whether path lies inside folder (both relative to the working directory)."""
    return folder is not None and Path(path).resolve().is_relative_to(Path(folder).resolve())


def load_sessions(sheet, synth_dir):
    """Read and check the sessions sheet; one row per session, sorted by date."""
    records, seen = [], {}
    for number, record in _sheet_rows(sheet):
        where = f"{sheet}, line {number} (session {record.get('session', '?')!r})"
        problem = _row_problem(record, synth_dir)
        if problem:
            raise WorkflowError(f"{where}: {problem}")
        if record["session"] in seen:
            raise WorkflowError(
                f"{where}: duplicate session id, already used on line {seen[record['session']]}")
        seen[record["session"]] = number
        for column in PATH_COLUMNS:
            if record[column] not in NOT_PATHS:
                record[column] = os.path.normpath(record[column])
        record["units"] = record["units"] or "m"
        records.append(record)
    frame = pd.DataFrame(records)
    frame = frame[SHEET_COLUMNS + [c for c in frame.columns if c not in SHEET_COLUMNS]]
    frame = frame.set_index("session").sort_values("date", kind="stable")
    same_day = frame.index[frame["date"].duplicated(keep=False)]
    if len(same_day):
        raise WorkflowError(
            f"{sheet}: sessions {', '.join(same_day)} share the date {frame.loc[same_day[0], 'date']};"
            " sessions are ordered by date, so every date must be distinct")
    return frame


# GPUs a training job asks the cluster for (resource `gpu`); 0 trains on CPU.
TRAINING_GPUS = config["cluster"]["training_gpus"]
SYNTH_DIR = os.path.normpath(config["synth"]["out_dir"]) if "synth" in config else None
SESSIONS = load_sessions(config["sessions"], SYNTH_DIR)

wildcard_constraints:
    session="|".join(re.escape(session) for session in SESSIONS.index),


def _raw(path):
    """A user's raw file is judged by existence only (re-copying a season must not re-run
    it); a scan the synth rule writes is an ordinary intermediate, so a new generator
    re-runs what depends on it."""
    return path if _under(path, SYNTH_DIR) else ancient(path)


def scan_file(wildcards):
    """The session's scan (see _raw)."""
    return _raw(SESSIONS.loc[wildcards.session, "scan"])


def _labels(session):
    return SESSIONS.loc[session, "labels"]


def labels_inputs(wildcards):
    """The sidecar labels file as an input, or nothing (no labels, or embedded in the scan)."""
    labels = _labels(wildcards.session)
    return [] if labels in ("", "embedded") else [_raw(labels)]


def labels_args(wildcards):
    """The ``--labels`` option of ``fruitpipe ingest`` for this session."""
    labels = _labels(wildcards.session)
    return f"--labels {shlex.quote(labels)}" if labels else ""


def is_labelled(session):
    """Whether the session has ground truth (embedded or a sidecar file)."""
    return _labels(session) != ""


def sessions_with_role(*roles):
    """Session ids whose role is one of roles, in date order."""
    return [s for s in SESSIONS.index if SESSIONS.loc[s, "role"] in roles]


def previous_session(session):
    """The session scanned before this one (pairs are keyed by the later session)."""
    position = SESSIONS.index.get_loc(session)
    return SESSIONS.index[position - 1] if position > 0 else None


def require_labels(target):
    """Stop before any job when a target that scores against ground truth has none to score."""
    if not any(is_labelled(s) for s in SESSIONS.index):
        raise WorkflowError(f"{target}: the sessions sheet {config['sessions']} has no labelled sessions"
                            " (a `labels` column) to score against")


def evaluated_sessions():
    """Test sessions that can be scored: they and their predecessor have ground truth."""
    return [s for s in sessions_with_role("test")
            if is_labelled(s) and previous_session(s) is not None and is_labelled(previous_session(s))]


def training_pairs(*roles):
    """Consecutive labelled (previous, current) pairs that models may learn from."""
    roles = roles or ("train", "val")
    pairs = []
    for current in SESSIONS.index:
        previous = previous_session(current)
        if (previous is not None and is_labelled(previous) and is_labelled(current)
                and SESSIONS.loc[previous, "role"] in roles and SESSIONS.loc[current, "role"] in roles):
            pairs.append((previous, current))
    return pairs


@functools.cache
def _module_file(module):
    """The file of a fruitpipe module or package (its __init__.py), or None (not fruitpipe's,
    or a name imported from a module rather than a module)."""
    parts = module.split(".")
    if parts[0] != PACKAGE_DIR.name:
        return None
    path = PACKAGE_DIR.joinpath(*parts[1:])
    for candidate in (path.with_suffix(".py"), path / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _statements(nodes):
    """Every statement in nodes and in their blocks, nested to any depth (imports are
    statements, so the expressions need not be walked)."""
    for node in nodes:
        yield node
        for block in ("body", "orelse", "finalbody", "handlers", "cases"):
            yield from _statements(getattr(node, block, ()))


@functools.cache
def _imported_files(path):
    """Files of the fruitpipe modules one file imports, anywhere in it (functions included),
    with the packages whose __init__.py each import runs."""
    modules = []
    for node in _statements(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)).body):
        if isinstance(node, ast.Import):
            modules += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                raise WorkflowError(f"{path}, line {node.lineno}: relative import (code_of() follows absolute ones)")
            modules += [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
    files = set()
    for module in modules:
        parts = module.split(".")
        files.update(_module_file(".".join(parts[:i])) for i in range(1, len(parts) + 1))
    return frozenset(files - {None})


def code_of(command):
    """The source files that `fruitpipe STAGE [ACTION]` runs for the action module ``command``
    (a path under src/fruitpipe, e.g. "commands/reid/describe.py"): the import closure of the
    entry point, of the module and of the packages it sits in, as tracked inputs, so a code
    change re-runs exactly the jobs that import it.

    The entry point imports every action module to build its parser, but runs only one; the
    other actions are not part of a job's code."""
    start = PACKAGE_DIR / command
    if not start.is_file():
        raise WorkflowError(f"code_of(): {start} does not exist")
    packages = [folder / "__init__.py" for folder in start.parents if folder.is_relative_to(PACKAGE_DIR)]
    seen, todo = set(), [PACKAGE_DIR / "cli.py", start, *packages]
    while todo:
        path = todo.pop()
        if path not in seen:
            seen.add(path)
            todo += _imported_files(path)
    return sorted(str(path) for path in seen)


def stage_targets():
    """End products of every stage but the report (which draws the tables among them)."""
    return [*register_targets(), *segment_targets(), *reid_targets(), *growth_targets()]


def all_targets():
    """What `all` builds; each stage's targets come from a function, not from include order."""
    return [*stage_targets(), *report_targets()]


def synth_outputs(column):
    """The sheet's files of one column ("scan" or "labels") that the synth rule writes."""
    if SYNTH_DIR is None:
        return []
    return [p for p in SESSIONS[column] if p not in NOT_PATHS and _under(p, SYNTH_DIR)]


def step_settings(*keys):
    """The ``--settings`` of a step: the config sections it reads (dotted keys), in config layout,
    as JSON. Only what the step reads, so a change re-runs only the jobs that read it."""
    picked = {}
    for key in keys:
        *parents, last = key.split(".")
        source, target = config, picked
        for part in parents:
            source, target = source[part], target.setdefault(part, {})
        target[last] = source[last]
    return json.dumps(picked, sort_keys=True)
