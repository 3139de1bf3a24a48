# Settings and input functions of rules/growth.smk (Python only).
#
# Tracks follow "links": a matcher run between consecutive sessions of ONE instances source
# (predicted -> predicted), unlike the evaluation's matches, whose previous side is always
# ground truth. For ground-truth instances the two are the same files.

GROWTH = config["growth"]
GROWTH_METHOD = GROWTH["method"]
GROWTH_INSTANCES = GROWTH["instances"]


def growth_sessions():
    """Sessions the growth tables cover: all, or the labelled ones for ground-truth fruit."""
    return [s for s in SESSIONS.index if GROWTH_INSTANCES != "ground_truth" or is_labelled(s)]


def link_file(method, instances, session):
    folder = "matches" if instances == "ground_truth" else "links"
    return f"results/{folder}/{method}/{instances}/{session}.parquet"


def _previous_fruits(wildcards):
    """The predecessor's fruit of the same instances source."""
    previous = previous_session(wildcards.session)
    if previous is None:
        raise WorkflowError(f"session {wildcards.session}: no previous session to link to")
    return f"results/fruits/{wildcards.instances}/{previous}.parquet"


def _previous_descriptors(wildcards):
    previous = previous_session(wildcards.session)
    if previous is None:
        raise WorkflowError(f"session {wildcards.session}: no previous session to link to")
    return f"results/descriptors/{wildcards.instances}/{previous}.parquet"


def _session_files(folder, sessions):
    return [f"{folder}/{s}.parquet" for s in sessions]


def growth_inputs(wildcards):
    """Fruit, points, predictions and links of every growth session."""
    sessions = growth_sessions()
    inputs = {
        "fruits": _session_files(f"results/fruits/{GROWTH_INSTANCES}", sessions),
        "points": _session_files("results/points", sessions),
        "links": [link_file(GROWTH_METHOD, GROWTH_INSTANCES, s) for s in sessions[1:]],
    }
    if GROWTH_INSTANCES != "ground_truth":
        inputs["instances"] = _session_files(f"results/instances/{GROWTH_INSTANCES}", sessions)
    return inputs


def growth_args(wildcards, input):
    """Command-line options naming the growth inputs in session order."""
    sessions = growth_sessions()
    parts = ["--session", *sessions, "--date", *(SESSIONS.loc[s, "date"] for s in sessions),
             "--fruits", *input.fruits, "--points", *input.points]
    if "instances" in input.keys():
        parts += ["--instances", *input.instances]
    parts += ["--links", *input.links]
    return " ".join(shlex.quote(str(p)) for p in parts)


def tracking_sessions():
    return [s for s in SESSIONS.index if is_labelled(s)]


def tracking_inputs(wildcards):
    """Ground truth, fruit, predictions and every method's links over the labelled sessions."""
    sessions = tracking_sessions()
    inputs = {
        "points": _session_files("results/points", sessions),
        "fruits": _session_files(f"results/fruits/{GROWTH_INSTANCES}", sessions),
        "links": [link_file(m, GROWTH_INSTANCES, s) for m in REID_METHODS for s in sessions[1:]],
    }
    if GROWTH_INSTANCES != "ground_truth":
        inputs["instances"] = _session_files(f"results/instances/{GROWTH_INSTANCES}", sessions)
    return inputs


def tracking_args(wildcards, input):
    sessions = tracking_sessions()
    parts = ["--session", *sessions, "--points", *input.points, "--fruits", *input.fruits]
    if "instances" in input.keys():
        parts += ["--instances", *input.instances]
    for method in REID_METHODS:
        parts += ["--method", method, *(link_file(method, GROWTH_INSTANCES, s) for s in sessions[1:])]
    return " ".join(shlex.quote(str(p)) for p in parts)


def growth_targets():
    """Growth tables and inspection clouds (two sessions or more), track scores (two labelled)."""
    targets = []
    if len(growth_sessions()) > 1:
        targets += ["results/growth/fruits.csv", *expand("results/inspect/{session}.laz", session=growth_sessions())]
    if len(tracking_sessions()) > 1:
        targets.append("results/metrics/tracking.csv")
    return targets
