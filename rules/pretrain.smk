# `snakemake --cores 2 pretrain`: the shipped models. Members of the family of generated
# seasons (config `pretrain`, docs/models.md) are written, ingested and labelled under
# results/pretrain/; the segmenter learns from every train member's sessions and is selected on
# the tune members', the matcher and the nearest-neighbour threshold learn from every
# consecutive pair of the train members (with pretrain.tied_pairs the matcher also from the same
# pairs as the new segmenter sees them: its fruit tied to the ground truth), the classical rules
# are tuned on the tune members.
# The install job copies the four models into models/ beside their model cards; it is the one
# job that writes outside results/, and models/ are no rule's outputs, so the rest of the
# workflow reads them without ever planning to retrain them.

wildcard_constraints:
    member=r"\d+",
    week=r"week\d+",


rule pretrain_synth:
    """One family member's season: scans and sidecar labels in the real formats."""
    input:
        code=code_of("commands/synth.py"),
    output:
        season=directory("results/pretrain/seasons/{member}"),
    log:
        "results/logs/pretrain_synth/{member}.log",
    params:
        settings=lambda wildcards: json.dumps({"synth": {"preset": PRETRAIN["preset"],
                                                         "overrides": PRETRAIN["overrides"]}}),
        role=lambda wildcards: PRETRAIN_MEMBERS[wildcards.member],
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    shell:
        "fruitpipe synth --settings {params.settings:q} --family-member {wildcards.member}"
        " --family-role {params.role} --out-dir {output.season:q} 2> {log:q}"


rule pretrain_ingest:
    """A member's session as a point table (the members are generated aligned: no registration)."""
    input:
        season="results/pretrain/seasons/{member}",
        code=code_of("commands/ingest.py"),
    output:
        points="results/pretrain/points/{member}/{week}.parquet",
    log:
        "results/logs/pretrain_ingest/{member}/{week}.log",
    params:
        scan=pretrain_scan,
        labels=pretrain_labels,
    threads: 1
    resources:
        mem_mb=3000,
        runtime=10,
    shell:
        "fruitpipe ingest {params.scan:q} {params.labels} --out {output.points:q} 2> {log:q}"


use rule gt_fruits as pretrain_gt_fruits with:
    input:
        points="results/pretrain/points/{member}/{week}.parquet",
        code=code_of("commands/segment/fruits.py"),
    output:
        fruits="results/pretrain/fruits/{member}/{week}.parquet",
    log:
        "results/logs/pretrain_gt_fruits/{member}/{week}.log",
    params:
        # Every labelled fruit, specks too: the shipped models learned so (docs/models.md).
        min_points=0,


use rule segment_train as pretrain_segmenter with:
    input:
        train=pretrain_points("train"),
        val=pretrain_points("tune", every=2),
        init=[],
        code=code_of("commands/segment/train.py"),
    output:
        model="results/pretrain/models/segmenter.pt",
        bandwidth="results/pretrain/models/segmenter_bandwidth.csv",
    log:
        "results/logs/pretrain/segmenter.log",
    benchmark:
        "results/benchmarks/pretrain/segmenter.tsv"
    params:
        settings=pretrain_settings("segment.preset", SEGMENT_PRESET, "segment.evaluate"),
        seed=config["seed"],
        init="",


use rule segment_baseline_tune as pretrain_classical with:
    input:
        val=pretrain_points("tune", every=2),
        init=[],
        code=code_of("commands/segment/baseline_tune.py"),
    output:
        params="results/pretrain/models/classical.json",
        trials="results/pretrain/models/classical_trials.csv",
    log:
        "results/logs/pretrain/classical.log",
    benchmark:
        "results/benchmarks/pretrain/classical.tsv"
    params:
        settings=step_settings("segment.classical", "segment.evaluate"),
        seed=config["seed"],
        init="",


use rule segment_infer as pretrain_infer with:
    input:
        model=rules.pretrain_segmenter.output.model,
        points="results/pretrain/points/{member}/{week}.parquet",
        code=code_of("commands/segment/infer.py"),
    output:
        instances="results/pretrain/instances/{member}/{week}.parquet",
        fruits="results/pretrain/predicted/{member}/{week}.parquet",
    log:
        "results/logs/pretrain_infer/{member}/{week}.log",
    benchmark:
        "results/benchmarks/pretrain_infer/{member}/{week}.tsv"


rule pretrain_tie:
    """A train member's predicted fruit named by the ground-truth fruit they stand for."""
    input:
        points="results/pretrain/points/{member}/{week}.parquet",
        fruits="results/pretrain/fruits/{member}/{week}.parquet",
        instances=rules.pretrain_infer.output.instances,
        predicted=rules.pretrain_infer.output.fruits,
        code=code_of("commands/reid/tie.py"),
    output:
        tied="results/pretrain/tied/{member}/{week}.parquet",
    log:
        "results/logs/pretrain_tie/{member}/{week}.log",
    params:
        iou=PRETRAIN["tie_iou"],
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    shell:
        "fruitpipe reid tie --points {input.points:q} --fruits {input.fruits:q}"
        " --predicted-instances {input.instances:q} --predicted-fruits {input.predicted:q}"
        " --iou {params.iou} --out {output.tied:q} 2> {log:q}"


use rule train_matcher as pretrain_matcher with:
    input:
        previous_points=matcher_pairs(0, "points"),
        previous_fruits=matcher_pairs(0, "fruits"),
        current_points=matcher_pairs(1, "points"),
        current_fruits=matcher_pairs(1, "fruits"),
        code=code_of("commands/reid/train.py"),
    output:
        model="results/pretrain/models/matcher.pt",
        summary="results/pretrain/models/matcher.json",
    log:
        "results/logs/pretrain/matcher.log",
    benchmark:
        "results/benchmarks/pretrain/matcher.tsv"
    params:
        settings=pretrain_settings("matcher"),
        seed=config["seed"],
        init="",


use rule tune_nn as pretrain_nn with:
    input:
        previous=pretrain_pairs(0, "fruits"),
        current=pretrain_pairs(1, "fruits"),
        code=code_of("commands/reid/tune_nn.py"),
    output:
        threshold="results/pretrain/models/nn_threshold.json",
    log:
        "results/logs/pretrain/nn.log",
    benchmark:
        "results/benchmarks/pretrain/nn.tsv"
    params:
        storage="results/pretrain/optuna/nn_threshold.sqlite",
        settings=step_settings("baselines.nn"),
        seed=config["seed"],
        init="",


rule pretrain:
    """Install the pretrained models under models/ with a model card each."""
    input:
        segmenter=rules.pretrain_segmenter.output.model,
        bandwidth=rules.pretrain_segmenter.output.bandwidth,
        classical=rules.pretrain_classical.output.params,
        matcher=rules.pretrain_matcher.output.model,
        matcher_summary=rules.pretrain_matcher.output.summary,
        nn=rules.pretrain_nn.output.threshold,
        heldout_previous=pretrain_pairs(0, "fruits", "tune"),
        heldout_current=pretrain_pairs(1, "fruits", "tune"),
        code=code_of("commands/models/install.py"),
    output:
        record="results/pretrain/installed.json",
    log:
        "results/logs/pretrain/install.log",
    params:
        settings=lambda wildcards: json.dumps({key: config[key] for key in
                                               ("seed", "pretrain", "segment", "matcher", "baselines")},
                                              sort_keys=True),
        out_dir=SHIPPED_DIR,
        code=lambda wildcards: " ".join(shlex.quote(path) for path in sorted(set(
            code_of("commands/segment/train.py") + code_of("commands/reid/train.py")
            + code_of("commands/reid/tune_nn.py") + code_of("commands/segment/baseline_tune.py")
            + code_of("commands/synth.py")))),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "fruitpipe models install --segmenter {input.segmenter:q} --bandwidth {input.bandwidth:q}"
        " --classical {input.classical:q} --matcher {input.matcher:q}"
        " --matcher-summary {input.matcher_summary:q} --nn {input.nn:q}"
        " --heldout-previous {input.heldout_previous:q} --heldout-current {input.heldout_current:q}"
        " --settings {params.settings:q} --code {params.code} --out-dir {params.out_dir:q}"
        " --record {output.record:q} 2> {log:q}"
