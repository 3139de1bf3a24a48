# The learned matcher (method `attention`): train encoder + matcher once on the labelled
# train/val pairs, describe every session's fruit, match each evaluated pair. Method
# `priors` is the same trained model's spatial and summary priors without the network.
#
# Scored by rules/reid.smk like the baselines once `attention` / `priors` are listed in
# config `reid_eval.methods`; this file only writes
# results/matches/{attention,priors}/{instances}/{session}.parquet. Settings and input functions
# are in rules/common_matcher.smk.

rule train_matcher:
    """Encoder + attention matcher on the ground-truth fruit of the train/val pairs (best validation mF1)."""
    input:
        previous_points=matcher_training((0, "points")),
        previous_fruits=matcher_training((0, "fruits")),
        current_points=matcher_training((1, "points")),
        current_fruits=matcher_training((1, "fruits")),
        init=init_inputs("matcher"),
        code=code_of("commands/reid/train.py"),
    output:
        model="results/models/matcher.pt",
        summary="results/models/matcher.json",
    log:
        "results/logs/train_matcher/train_matcher.log",
    benchmark:
        "results/benchmarks/train_matcher/train_matcher.tsv"
    params:
        settings=training_settings("matcher", "matcher"),
        seed=config["seed"],
        init=init_args("matcher"),
    threads: 2
    resources:
        mem_mb=4000,
        runtime=60,
        gpu=TRAINING_GPUS,
    shell:
        "fruitpipe reid train --previous-points {input.previous_points:q} --previous-fruits {input.previous_fruits:q}"
        " --current-points {input.current_points:q} --current-fruits {input.current_fruits:q}"
        " --train-seed {params.seed} --settings {params.settings:q} --threads {threads} {params.init}"
        " --out {output.model:q} --summary {output.summary:q} 2> {log:q}"


rule describe:
    """Learned descriptors of one session's fruit (ground truth or a segmenter's)."""
    input:
        points="results/points/{session}.parquet",
        fruits="results/fruits/{instances}/{session}.parquet",
        model=model_file("matcher"),
        code=code_of("commands/reid/describe.py"),
    output:
        descriptors="results/descriptors/{instances}/{session}.parquet",
    log:
        "results/logs/describe/{instances}/{session}.log",
    benchmark:
        "results/benchmarks/describe/{instances}/{session}.tsv"
    params:
        seed=config["seed"],
        settings=step_settings("matcher.support", "matcher.network"),
    threads: 1
    resources:
        mem_mb=3000,
        runtime=10,
    shell:
        "fruitpipe reid describe --points {input.points:q} --fruits {input.fruits:q} --model {input.model:q}"
        " --settings {params.settings:q} --seed {params.seed} --threads {threads} --out {output.descriptors:q}"
        " 2> {log:q}"


rule match_attention:
    """Attention-matcher matches of a session's fruit to the previous session's ground truth."""
    input:
        previous=previous_gt_descriptors,
        current="results/descriptors/{instances}/{session}.parquet",
        model=model_file("matcher"),
        code=code_of("commands/reid/match.py"),
    output:
        matches="results/matches/attention/{instances}/{session}.parquet",
    log:
        "results/logs/match_attention/{instances}/{session}.log",
    params:
        assignment=config["matcher"]["network"]["assignment"],
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    shell:
        "fruitpipe reid match --model {input.model:q} --previous {input.previous:q} --current {input.current:q}"
        " --assignment {params.assignment} --threads {threads} --out {output.matches:q} 2> {log:q}"


rule match_priors:
    """The trained matcher's fused priors alone (no learned logit): distance and summary change."""
    input:
        previous=previous_gt_descriptors,
        current="results/descriptors/{instances}/{session}.parquet",
        model=model_file("matcher"),
        code=code_of("commands/reid/match.py"),
    output:
        matches="results/matches/priors/{instances}/{session}.parquet",
    log:
        "results/logs/match_priors/{instances}/{session}.log",
    params:
        assignment=config["matcher"]["network"]["assignment"],
        scores="priors",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    shell:
        "fruitpipe reid match --scores {params.scores} --model {input.model:q} --previous {input.previous:q}"
        " --current {input.current:q} --assignment {params.assignment} --threads {threads}"
        " --out {output.matches:q} 2> {log:q}"


use rule match_priors as match_network with:
    output:
        matches="results/matches/network/{instances}/{session}.parquet",
    log:
        "results/logs/match_network/{instances}/{session}.log",
    params:
        assignment=config["matcher"]["network"]["assignment"],
        scores="network",
