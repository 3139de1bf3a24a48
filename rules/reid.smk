# Re-identification evaluation and baselines: ground-truth fruit tables, the nearest-neighbour
# (Optuna-tuned epsilon) and Riccardi matches, per-pair scores at every level,
# results/reid_metrics.csv.
#
# A pair is keyed by its current session; the previous side is always ground-truth fruit.
# Methods and instance sources plug in by name through config `reid_eval`: a matcher only
# has to write results/matches/{method}/{instances}/{session}.parquet (nn and riccardi
# are built here), a segmenter results/fruits/{segmenter}/{session}.parquet and
# results/instances/{segmenter}/{session}.parquet.

rule gt_fruits:
    """Ground-truth fruit table (centre, radius, colour) of a labelled session: its labelled fruit
    seen by at least reid_eval.min_points points."""
    input:
        points="results/points/{session}.parquet",
        code=code_of("commands/segment/fruits.py"),
    output:
        fruits="results/fruits/ground_truth/{session}.parquet",
    log:
        "results/logs/gt_fruits/{session}.log",
    params:
        min_points=REID_EVAL["min_points"],
    threads: 1
    resources:
        mem_mb=lambda wildcards, input: max(1000, int(4 * input.size_mb)),
        runtime=5,
    shell:
        "fruitpipe segment fruits {input.points:q} --min-points {params.min_points}"
        " --out {output.fruits:q} 2> {log:q}"


rule tune_nn:
    """Nearest-neighbour epsilon maximising mF1 on the training pair(s) (Optuna, study kept in SQLite)."""
    input:
        previous=_training_fruits(0),
        current=_training_fruits(1),
        init=init_inputs("nn"),
        code=code_of("commands/reid/tune_nn.py"),
    output:
        threshold="results/models/nn_threshold.json",
    log:
        "results/logs/tune_nn/tune_nn.log",
    benchmark:
        "results/benchmarks/tune_nn/tune_nn.tsv"
    params:
        # Not an output: Snakemake would delete it before a re-run, and reusing it is the point.
        storage="results/optuna/nn_threshold.sqlite",
        settings=step_settings("baselines.nn"),
        seed=config["seed"],
        init=init_args("nn"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    shell:
        "fruitpipe reid tune-nn --previous {input.previous:q} --current {input.current:q}"
        " --storage {params.storage:q} --settings {params.settings:q}"
        " --seed {params.seed} {params.init} --out {output.threshold:q} 2> {log:q}"


rule match_nn:
    """Nearest-neighbour matches of a session's fruit to the previous session's ground truth."""
    input:
        previous=_previous_gt_fruits,
        current="results/fruits/{instances}/{session}.parquet",
        threshold=model_file("nn"),
        code=code_of("commands/reid/baseline.py"),
    output:
        matches="results/matches/nn/{instances}/{session}.parquet",
    log:
        "results/logs/match_nn/{instances}/{session}.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "fruitpipe reid baseline --method nn --previous {input.previous:q} --current {input.current:q}"
        " --threshold-file {input.threshold:q} --out {output.matches:q} 2> {log:q}"


rule match_riccardi:
    """Riccardi et al. sector-histogram matches (Hungarian within the gate)."""
    input:
        previous=_previous_gt_fruits,
        current="results/fruits/{instances}/{session}.parquet",
        code=code_of("commands/reid/baseline.py"),
    output:
        matches="results/matches/riccardi/{instances}/{session}.parquet",
    log:
        "results/logs/match_riccardi/{instances}/{session}.log",
    params:
        settings=step_settings("baselines.riccardi"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "fruitpipe reid baseline --method riccardi --previous {input.previous:q} --current {input.current:q}"
        " --settings {params.settings:q} --out {output.matches:q} 2> {log:q}"


rule evaluate_reid:
    """Scores of one pair and instances source for every matcher at each of its levels (GT, or
    every IoU threshold of reid_eval.levels): one process, the tie to ground truth computed once."""
    input:
        unpack(_level_inputs),
        previous=_previous_gt_fruits,
        current=lambda wildcards: _gt_fruits(wildcards.session),
        matches=expand("results/matches/{method}/{{instances}}/{{session}}.parquet", method=REID_METHODS),
        code=code_of("commands/reid/evaluate.py"),
    output:
        metrics=expand("results/metrics/reid/{method}/{{instances}}/{{session}}.csv", method=REID_METHODS),
    log:
        "results/logs/evaluate_reid/{instances}/{session}.log",
    params:
        # The levels and the IoU mode are in the command line: a change of either re-runs the
        # predicted sources' jobs only (ground_truth is scored at level GT alone).
        levels=lambda wildcards: " ".join(_levels_of(wildcards.instances)),
        level_args=_level_args,
        scores=_score_args,
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    shell:
        "fruitpipe reid evaluate --instances {wildcards.instances} --session {wildcards.session}"
        " --levels {params.levels} --previous-fruits {input.previous:q} --current-fruits {input.current:q}"
        " {params.scores} {params.level_args} 2> {log:q}"


rule aggregate_reid:
    """All pairs, methods, instance sources and levels in one table, with pooled and averaged rows."""
    input:
        metrics=lambda wildcards: reid_metric_files(),
        code=code_of("commands/reid/aggregate.py"),
    output:
        table="results/reid_metrics.csv",
    log:
        "results/logs/aggregate_reid/aggregate_reid.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "fruitpipe reid aggregate {input.metrics:q} --out {output.table:q} 2> {log:q}"
