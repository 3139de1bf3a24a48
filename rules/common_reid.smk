# Settings and input functions of rules/reid.smk (Python only: Snakemake's lint wants rule
# files free of function definitions). The Snakefile includes it after rules/common.smk.

REID_EVAL = config["reid_eval"]
REID_METHODS = list(REID_EVAL["methods"])
REID_INSTANCES = list(REID_EVAL["instances"])
# Level names as the paper writes them (0.05, 0.10, ...); finer levels keep their digits.
REID_LEVELS = [f"{float(level):.2f}" if round(float(level), 2) == float(level) else repr(float(level))
               for level in REID_EVAL["levels"]]
REID_IOU_MODE = REID_EVAL["iou_mode"]


def _gt_fruits(session):
    return f"results/fruits/ground_truth/{session}.parquet"


def _previous_gt_fruits(wildcards):
    """The predecessor's ground-truth fruit; a pair needs a labelled predecessor."""
    previous = previous_session(wildcards.session)
    if previous is None or not is_labelled(previous):
        raise WorkflowError(f"session {wildcards.session}: no labelled previous session to match against")
    return _gt_fruits(previous)


def _training_fruits(side):
    """Ground-truth fruit of one side of every training pair (the tuning step needs at least one)."""
    def inputs(wildcards):
        pairs = training_pairs()
        if not pairs:
            raise WorkflowError("tuning the nearest-neighbour threshold needs a labelled train/val session pair")
        return [_gt_fruits(pair[side]) for pair in pairs]
    return inputs


def _levels_of(instances):
    """The levels a source is scored at: GT for ground-truth instances, else every IoU level."""
    return ["GT"] if instances == "ground_truth" else REID_LEVELS


def _level_inputs(wildcards):
    """Predicted fruit (and, for point IoU, the per-point tables) of a predicted source."""
    if wildcards.instances == "ground_truth":
        return {}
    inputs = {"predicted_fruits": f"results/fruits/{wildcards.instances}/{wildcards.session}.parquet"}
    if REID_IOU_MODE == "points":
        inputs["points"] = f"results/points/{wildcards.session}.parquet"
        inputs["predicted_instances"] = f"results/instances/{wildcards.instances}/{wildcards.session}.parquet"
    return inputs


def _level_args(wildcards):
    """The settings (the IoU mode) and the options naming the inputs of :func:`_level_inputs` (none
    for ground-truth instances, so a change of ``iou_mode`` re-runs only the predicted sources)."""
    inputs = _level_inputs(wildcards)
    if not inputs:
        return ""
    named = " ".join(f"--{name.replace('_', '-')} {shlex.quote(path)}" for name, path in inputs.items())
    return f"--settings {shlex.quote(step_settings('reid_eval.iou_mode'))} {named}"


def _score_args(wildcards, input, output):
    """One ``--score METHOD MATCHES OUT`` per matcher, in the order of reid_eval.methods."""
    return " ".join(f"--score {method} {shlex.quote(matches)} {shlex.quote(out)}"
                    for method, matches, out in zip(REID_METHODS, input.matches, output.metrics))


def reid_metric_files():
    """Every per-pair CSV (all levels of a method, instances source and session) the aggregate collects."""
    require_labels("results/reid_metrics.csv")
    sessions = evaluated_sessions()
    if not sessions:
        raise WorkflowError("results/reid_metrics.csv needs a labelled test session with a labelled predecessor")
    return expand("results/metrics/reid/{method}/{instances}/{session}.csv",
                  method=REID_METHODS, instances=REID_INSTANCES, session=sessions)


def reid_targets():
    """The re-identification scores, when a test pair can be scored."""
    return ["results/reid_metrics.csv"] if evaluated_sessions() else []
