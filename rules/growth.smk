# Season-long tracks and what agronomists read: CSV growth tables, inspection clouds, and
# (with ground truth) scores of the tracks themselves.

use rule match_nn as link_nn with:
    input:
        previous=_previous_fruits,
        current="results/fruits/{instances}/{session}.parquet",
        threshold=model_file("nn"),
        code=code_of("commands/reid/baseline.py"),
    output:
        matches="results/links/nn/{instances}/{session}.parquet",
    log:
        "results/logs/link_nn/{instances}/{session}.log",


use rule match_riccardi as link_riccardi with:
    input:
        previous=_previous_fruits,
        current="results/fruits/{instances}/{session}.parquet",
        code=code_of("commands/reid/baseline.py"),
    output:
        matches="results/links/riccardi/{instances}/{session}.parquet",
    log:
        "results/logs/link_riccardi/{instances}/{session}.log",


use rule match_attention as link_attention with:
    input:
        previous=_previous_descriptors,
        current="results/descriptors/{instances}/{session}.parquet",
        model=model_file("matcher"),
        code=code_of("commands/reid/match.py"),
    output:
        matches="results/links/attention/{instances}/{session}.parquet",
    log:
        "results/logs/link_attention/{instances}/{session}.log",


use rule match_priors as link_priors with:
    input:
        previous=_previous_descriptors,
        current="results/descriptors/{instances}/{session}.parquet",
        model=model_file("matcher"),
        code=code_of("commands/reid/match.py"),
    output:
        matches="results/links/priors/{instances}/{session}.parquet",
    log:
        "results/logs/link_priors/{instances}/{session}.log",


use rule match_network as link_network with:
    input:
        previous=_previous_descriptors,
        current="results/descriptors/{instances}/{session}.parquet",
        model=model_file("matcher"),
        code=code_of("commands/reid/match.py"),
    output:
        matches="results/links/network/{instances}/{session}.parquet",
    log:
        "results/logs/link_network/{instances}/{session}.log",


rule growth:
    """Tracks of the configured matcher over the season, and the three growth tables."""
    input:
        unpack(growth_inputs),
        code=code_of("commands/growth/tables.py"),
    output:
        fruits="results/growth/fruits.csv",
        weekly="results/growth/weekly.csv",
        observations="results/growth/observations.csv",
        dictionary="results/growth/README.md",
    log:
        "results/logs/growth/growth.log",
    params:
        files=growth_args,
        method=GROWTH_METHOD,
        instances=GROWTH_INSTANCES,
        settings=step_settings("growth.max_gap", "growth.gap_distance"),
        out_dir=lambda wildcards, output: os.path.dirname(output.fruits),
    threads: 1
    resources:
        mem_mb=lambda wildcards, input: max(2000, int(3 * input.size_mb)),
        runtime=10,
    shell:
        "fruitpipe growth tables {params.files} --method {params.method} --instances-name {params.instances}"
        " --settings {params.settings:q} --out-dir {params.out_dir:q}"
        " 2> {log:q}"


rule inspect:
    """The session's points with semantic, instance and track_id, for CloudCompare."""
    input:
        points="results/points/{session}.parquet",
        instances=lambda wildcards: ([] if GROWTH_INSTANCES == "ground_truth"
                                     else f"results/instances/{GROWTH_INSTANCES}/{wildcards.session}.parquet"),
        tracks=rules.growth.output.fruits,
        code=code_of("commands/growth/inspect.py"),
    output:
        laz="results/inspect/{session}.laz",
    log:
        "results/logs/inspect/{session}.log",
    params:
        instances=lambda wildcards, input: f"--instances {shlex.quote(input.instances)}" if input.instances else "",
    threads: 1
    resources:
        mem_mb=lambda wildcards, input: max(1000, int(4 * input.size_mb)),
        runtime=5,
    shell:
        "fruitpipe growth inspect --points {input.points:q} {params.instances} --tracks {input.tracks:q}"
        " --session {wildcards.session} --out {output.laz:q} 2> {log:q}"


rule tracking:
    """Whole tracks, ID switches and fragmentations of every matcher's tracks (labelled sessions)."""
    input:
        unpack(tracking_inputs),
        code=code_of("commands/growth/tracking.py"),
    output:
        table="results/metrics/tracking.csv",
    log:
        "results/logs/tracking/tracking.log",
    params:
        files=tracking_args,
        instances=GROWTH_INSTANCES,
        settings=step_settings("growth.max_gap", "growth.gap_distance", "growth.tracking_tau"),
    threads: 1
    resources:
        mem_mb=lambda wildcards, input: max(2000, int(3 * input.size_mb)),
        runtime=10,
    shell:
        "fruitpipe growth tracking {params.files} --instances-name {params.instances} --settings {params.settings:q}"
        " --out {output.table:q} 2> {log:q}"
