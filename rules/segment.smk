# Fruit instance segmentation: the learned segmenter (minkpanoptic) and the classical
# baseline (classical). Both are fitted once, on the train/val rows only, so a new test
# week adds only its own infer/baseline/evaluate jobs; every session is segmented; every
# labelled session is scored, and the scores are gathered in results/segmentation_metrics.csv.

rule segment_train:
    """Train the sparse U-Net on the train rows; pick weights and bandwidth on the val rows."""
    input:
        train=expand("results/points/{session}.parquet", session=SEGMENT_TRAIN),
        val=expand("results/points/{session}.parquet", session=SEGMENT_VAL),
        init=init_inputs("segmenter"),
        code=code_of("commands/segment/train.py"),
    output:
        model="results/models/segmenter.pt",
        bandwidth="results/metrics/segmentation/bandwidth.csv",
    log:
        "results/logs/segment_train/segmenter.log",
    benchmark:
        "results/benchmarks/segment_train/segmenter.tsv"
    params:
        settings=training_settings("segmenter", "segment.preset", SEGMENT_PRESET, "segment.evaluate"),
        seed=config["seed"],
        init=init_args("segmenter"),
        scratch=scratch_args(),
    threads: 2
    resources:
        mem_mb=6000,
        runtime=60,
        gpu=TRAINING_GPUS,
    shell:
        "fruitpipe segment train --train {input.train:q} --val {input.val:q}"
        " --settings {params.settings:q} --seed {params.seed} --threads {threads} {params.init}"
        " {params.scratch} --out {output.model:q}"
        " --bandwidth-table {output.bandwidth:q} 2> {log:q}"


rule segment_infer:
    """Segment a whole row in stitched tiles with the trained network (self-trained on the scan)."""
    input:
        model=model_file("segmenter"),
        points="results/points/{session}.parquet",
        code=code_of("commands/segment/infer.py"),
    output:
        instances="results/instances/minkpanoptic/{session}.parquet",
        fruits="results/fruits/minkpanoptic/{session}.parquet",
    log:
        "results/logs/segment_infer/{session}.log",
    benchmark:
        "results/benchmarks/segment_infer/{session}.tsv"
    params:
        # Tiles and stitching may change without retraining; the model block is checked against the model's.
        settings=step_settings("segment.preset", f"{SEGMENT_PRESET}.infer", f"{SEGMENT_PRESET}.model"),
        min_thickness=config["segment"]["min_thickness"],
        max_piece_residual=config["segment"]["max_piece_residual"],
        min_confidence=config["segment"]["min_confidence"],
        self_train_epochs=self_train_epochs(),
        self_train_lr=config["segment"]["self_train_lr"],
        seed=config["seed"],
    threads: 2
    resources:
        mem_mb=4000,
        runtime=20,
    shell:
        "fruitpipe segment infer --model {input.model:q} --points {input.points:q}"
        " --settings {params.settings:q} --threads {threads} --name minkpanoptic"
        " --min-thickness {params.min_thickness} --max-piece-residual {params.max_piece_residual}"
        " --min-confidence {params.min_confidence} --self-train-epochs {params.self_train_epochs}"
        " --self-train-lr {params.self_train_lr} --seed {params.seed}"
        " --out-instances {output.instances:q} --out-fruits {output.fruits:q} 2> {log:q}"


rule segment_baseline_tune:
    """Tune the classical segmenter's rules and DBSCAN on the val rows (Optuna)."""
    input:
        val=expand("results/points/{session}.parquet", session=CLASSICAL_TUNE),
        init=init_inputs("classical"),
        code=code_of("commands/segment/baseline_tune.py"),
    output:
        params="results/models/classical.json",
        trials="results/metrics/segmentation/classical_trials.csv",
    log:
        "results/logs/segment_baseline_tune/classical.log",
    benchmark:
        "results/benchmarks/segment_baseline_tune/classical.tsv"
    params:
        settings=step_settings("segment.classical", "segment.evaluate"),
        seed=config["seed"],
        init=init_args("classical"),
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    shell:
        "fruitpipe segment baseline-tune --val {input.val:q} --settings {params.settings:q}"
        " --seed {params.seed} {params.init} --out {output.params:q}"
        " --trials {output.trials:q} 2> {log:q}"


rule segment_baseline:
    """Segment a whole row with the tuned classical segmenter."""
    input:
        params=model_file("classical"),
        points="results/points/{session}.parquet",
        code=code_of("commands/segment/baseline.py"),
    output:
        instances="results/instances/classical/{session}.parquet",
        fruits="results/fruits/classical/{session}.parquet",
    log:
        "results/logs/segment_baseline/{session}.log",
    threads: 1
    resources:
        mem_mb=3000,
        runtime=10,
    shell:
        "fruitpipe segment baseline --params {input.params:q} --points {input.points:q}"
        " --name classical --out-instances {output.instances:q} --out-fruits {output.fruits:q}"
        " 2> {log:q}"


rule segment_evaluate:
    """Panoptic scores (IoU, RQ, SQ, PQ per class) of both segmenters on one labelled row."""
    input:
        points="results/points/{session}.parquet",
        minkpanoptic="results/instances/minkpanoptic/{session}.parquet",
        classical="results/instances/classical/{session}.parquet",
        code=code_of("commands/segment/evaluate.py"),
    output:
        metrics="results/metrics/segmentation/{session}.csv",
    log:
        "results/logs/segment_evaluate/{session}.log",
    params:
        settings=step_settings("segment.evaluate"),
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    shell:
        "fruitpipe segment evaluate --points {input.points:q} --session {wildcards.session}"
        " --predictions minkpanoptic={input.minkpanoptic:q} classical={input.classical:q}"
        " --settings {params.settings:q} --out {output.metrics:q} 2> {log:q}"


rule segment_metrics:
    """All labelled sessions' segmentation scores in one table."""
    input:
        metrics=segment_metric_files,
        code=code_of("commands/segment/report.py"),
    output:
        table="results/segmentation_metrics.csv",
    log:
        "results/logs/segment_metrics/all.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "fruitpipe segment report {input.metrics:q} --out {output.table:q} 2> {log:q}"
