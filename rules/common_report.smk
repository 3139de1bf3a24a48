# Settings and input functions of rules/report.smk (Python only). The report draws what the
# other stages are set to build: a figure exists when its table is among stage_targets(), so
# a workflow without ground truth or without growth tables still gets a report of the rest.

REPORT = config["report"]
REPORT_TABLES = {  # report name: (source table, title, note)
    "reid_metrics": ("results/reid_metrics.csv", "Re-identification scores",
                     "One row per method, instances source, level, session pair and protocol, in percent; "
                     "session 'all' pools the pairs' counts, level 'avg' averages over the IoU levels."),
    "segmentation_metrics": ("results/segmentation_metrics.csv", "Segmentation scores",
                             "Panoptic scores (percent) per labelled session, segmenter and class."),
    "weekly": ("results/growth/weekly.csv", "Fruit per session",
               "Counts, new and disappeared tracks, mean fitted size and ripe fruit per session."),
    "tracking": ("results/metrics/tracking.csv", "Track scores",
                 "Per method: ground-truth fruit whose whole history is one track, ID switches and "
                 "fragmentations, and TrackEval's HOTA, DetA, AssA, LocA, IDF1 (percent) and IDSW."),
}
REPORT_TABLE_TRIGGERS = {  # a table is drawn when its stage builds this target
    "reid_metrics": "results/reid_metrics.csv",
    "segmentation_metrics": "results/segmentation_metrics.csv",
    "weekly": "results/growth/fruits.csv",
    "tracking": "results/metrics/tracking.csv",
}


def report_tables():
    """Names of the tables whose stage is part of this run."""
    targets = stage_targets()
    return [name for name, target in REPORT_TABLE_TRIGGERS.items() if target in targets]


REPORT_MATCH_METHODS = REPORT["match_methods"] or REID_METHODS


def report_match_pictures():
    """One top-down picture per scored method, instances source and evaluated session."""
    if "results/reid_metrics.csv" not in reid_targets():
        return []
    return expand("results/report/matches/{method}/{instances}/{session}.png",
                  method=REPORT_MATCH_METHODS,
                  instances=REPORT["match_instances"] or REID_INSTANCES, session=evaluated_sessions())


def report_targets():
    """Every figure and table of the report that this run can build."""
    tables = report_tables()
    targets = [f"results/report/tables/{name}.html" for name in tables]
    if "reid_metrics" in tables:
        targets += ["results/report/reid_radar.png", "results/report/reid_levels.png"]
    if "segmentation_metrics" in tables:
        targets.append("results/report/segmentation_pq.png")
    if "weekly" in tables:
        targets += ["results/report/growth_tracks.png", "results/report/fruit_counts.png"]
    return targets + report_match_pictures()


def report_match_inputs(wildcards):
    """The pair's fruit, every pictured matcher's matches, the scan (context), and what ties
    predicted fruit to ground truth."""
    previous = previous_session(wildcards.session)
    inputs = {
        "previous": f"results/fruits/ground_truth/{previous}.parquet",
        "current": f"results/fruits/{wildcards.instances}/{wildcards.session}.parquet",
        "matches": [f"results/matches/{method}/{wildcards.instances}/{wildcards.session}.parquet"
                    for method in REPORT_MATCH_METHODS],
        "points": f"results/points/{wildcards.session}.parquet",
    }
    if wildcards.instances != "ground_truth":
        inputs["gt_fruits"] = f"results/fruits/ground_truth/{wildcards.session}.parquet"
        if REID_IOU_MODE == "points":
            inputs["predicted_instances"] = f"results/instances/{wildcards.instances}/{wildcards.session}.parquet"
    return inputs


def report_match_args(wildcards, input, output):
    """Options of ``fruitpipe report matches`` for the inputs above: one ``--picture`` per matcher,
    and its settings (the section knobs, and for predicted instances how they are tied to ground truth)."""
    parts = ["--previous-session", previous_session(wildcards.session)]
    for method, matches, picture in zip(REPORT_MATCH_METHODS, input.matches, output.pictures):
        parts += ["--picture", method, matches, picture]
    for name in ("gt_fruits", "predicted_instances"):
        if name in input.keys():
            parts += [f"--{name.replace('_', '-')}", input[name]]
    keys = ["report.section_start", "report.section_length", "report.max_points"]
    if wildcards.instances != "ground_truth":
        keys += ["reid_eval.iou_mode", "report.match_level"]
    parts += ["--settings", step_settings(*keys)]
    return " ".join(shlex.quote(str(p)) for p in parts)
