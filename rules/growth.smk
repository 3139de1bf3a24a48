# Season-long tracks and what agronomists read: CSV growth tables, inspection clouds, and
# (with ground truth) scores of the tracks themselves.

if len(growth_sessions()) > 1:
    ALL_TARGETS.append("results/growth/fruits.csv")
    ALL_TARGETS.extend(expand("results/inspect/{session}.laz", session=growth_sessions()))
if len(tracking_sessions()) > 1:
    ALL_TARGETS.append("results/metrics/tracking.csv")


use rule match_nn as link_nn with:
    input:
        previous=_previous_fruits,
        current="results/fruits/{instances}/{session}.parquet",
        threshold=rules.tune_nn.output.threshold,
        code=code("commands/match.py", "baselines/nearest.py", "assign.py", "io/matches.py", "io/fruits.py"),
    output:
        matches="results/links/nn/{instances}/{session}.parquet",
    log:
        "results/logs/link_nn/{instances}/{session}.log",


use rule match_riccardi as link_riccardi with:
    input:
        previous=_previous_fruits,
        current="results/fruits/{instances}/{session}.parquet",
        code=code("commands/match.py", "baselines/riccardi.py", "assign.py", "io/matches.py", "io/fruits.py"),
    output:
        matches="results/links/riccardi/{instances}/{session}.parquet",
    log:
        "results/logs/link_riccardi/{instances}/{session}.log",


use rule match_attention as link_attention with:
    input:
        previous=_previous_descriptors,
        current="results/descriptors/{instances}/{session}.parquet",
        model=rules.train_matcher.output.model,
        code=code("commands/reid.py", "torch_setup.py", "reid", "assign.py", "io/matches.py"),
    output:
        matches="results/links/attention/{instances}/{session}.parquet",
    log:
        "results/logs/link_attention/{instances}/{session}.log",


rule growth:
    """Tracks of the configured matcher over the season, and the three growth tables."""
    input:
        unpack(growth_inputs),
        code=code("growth", "commands/growth.py", "io/fruits.py", "io/points.py", "io/matches.py", "io/instances.py"),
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
        max_gap=GROWTH.get("max_gap", 1),
        gap_distance=GROWTH.get("gap_distance", 0.03),
        out_dir=lambda wildcards, output: os.path.dirname(output.fruits),
    threads: 1
    resources:
        mem_mb=lambda wildcards, input: max(2000, int(3 * input.size_mb)),
        runtime=10,
    shell:
        "fruitpipe growth {params.files} --method {params.method} --instances-name {params.instances}"
        " --max-gap {params.max_gap} --gap-distance {params.gap_distance} --out-dir {params.out_dir:q}"
        " 2> {log:q}"


rule inspect:
    """The session's points with semantic, instance and track_id, for CloudCompare."""
    input:
        points="results/points/{session}.parquet",
        instances=lambda wildcards: ([] if GROWTH_INSTANCES == "ground_truth"
                                     else f"results/instances/{GROWTH_INSTANCES}/{wildcards.session}.parquet"),
        tracks=rules.growth.output.fruits,
        code=code("commands/inspect.py", "io/inspection.py", "io/points.py", "io/instances.py", "io/csv_tables.py"),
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
        "fruitpipe inspect --points {input.points:q} {params.instances} --tracks {input.tracks:q}"
        " --session {wildcards.session} --out {output.laz:q} 2> {log:q}"


rule tracking:
    """Whole tracks, ID switches and fragmentations of every matcher's tracks (labelled sessions)."""
    input:
        unpack(tracking_inputs),
        code=code("commands/tracking.py", "growth/tracks.py", "metrics/tracking.py", "metrics/association.py",
                  "io/fruits.py", "io/points.py", "io/matches.py", "io/instances.py"),
    output:
        table="results/metrics/tracking.csv",
    log:
        "results/logs/tracking/tracking.log",
    params:
        files=tracking_args,
        instances=GROWTH_INSTANCES,
        tau=GROWTH.get("tracking_tau", 0.5),
        max_gap=GROWTH.get("max_gap", 1),
        gap_distance=GROWTH.get("gap_distance", 0.03),
    threads: 1
    resources:
        mem_mb=lambda wildcards, input: max(2000, int(3 * input.size_mb)),
        runtime=10,
    shell:
        "fruitpipe tracking {params.files} --instances-name {params.instances} --tau {params.tau}"
        " --max-gap {params.max_gap} --gap-distance {params.gap_distance} --out {output.table:q} 2> {log:q}"
