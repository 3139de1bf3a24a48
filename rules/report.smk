# The figures and tables of `snakemake --report results/report.html`: every output here is
# marked report(...) with a caption in workflow/report/. Build them first (they are part of
# `all`, or `snakemake --cores 2 report_figures`), then render the report.

rule report_figures:
    """Every figure and table the report shows (a target to build before `--report`)."""
    input:
        report_targets(),


rule report_table:
    """A metrics CSV as an HTML page (the report shows HTML, and offers CSV only as a download)."""
    input:
        table=lambda wildcards: REPORT_TABLES[wildcards.table][0],
        code=code_of("commands/report/table.py"),
    output:
        page=report("results/report/tables/{table}.html", caption="../workflow/report/table.rst",
                    category="Tables", labels={"table": "{table}"}),
    log:
        "results/logs/report_table/{table}.log",
    wildcard_constraints:
        table="|".join(REPORT_TABLES),
    params:
        title=lambda wildcards: REPORT_TABLES[wildcards.table][1],
        note=lambda wildcards: REPORT_TABLES[wildcards.table][2],
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "fruitpipe report table --table {input.table:q} --title {params.title:q} --note {params.note:q}"
        " --out {output.page:q} 2> {log:q}"


rule report_reid_radar:
    """Radar of F1p, F1n and mF1 per level and method (pooled pairs)."""
    input:
        metrics="results/reid_metrics.csv",
        code=code_of("commands/report/reid_radar.py"),
    output:
        png=report("results/report/reid_radar.png", caption="../workflow/report/reid_radar.rst",
                   category="Re-identification", labels={"figure": "radar"}),
    log:
        "results/logs/report_reid_radar/reid_radar.log",
    params:
        settings=step_settings("report.protocol"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "fruitpipe report reid-radar --metrics {input.metrics:q} --settings {params.settings:q}"
        " --out {output.png:q} 2> {log:q}"


rule report_reid_levels:
    """mF1 against the IoU level per method and instances source, one panel per protocol."""
    input:
        metrics="results/reid_metrics.csv",
        code=code_of("commands/report/reid_levels.py"),
    output:
        png=report("results/report/reid_levels.png", caption="../workflow/report/reid_levels.rst",
                   category="Re-identification", labels={"figure": "mF1 by level"}),
    log:
        "results/logs/report_reid_levels/reid_levels.log",
    params:
        settings=step_settings("report.protocols"),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "fruitpipe report reid-levels --metrics {input.metrics:q} --settings {params.settings:q}"
        " --out {output.png:q} 2> {log:q}"


rule report_segmentation:
    """Panoptic quality per labelled session and segmenter."""
    input:
        metrics="results/segmentation_metrics.csv",
        code=code_of("commands/report/segmentation.py"),
    output:
        png=report("results/report/segmentation_pq.png", caption="../workflow/report/segmentation_pq.rst",
                   category="Segmentation", labels={"figure": "PQ per session"}),
    log:
        "results/logs/report_segmentation/segmentation_pq.log",
    params:
        # The session order of the x axis: the scored sessions by date (not the whole sheet).
        sessions=" ".join(s for s in SESSIONS.index if is_labelled(s)),
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "fruitpipe report segmentation --metrics {input.metrics:q} --sessions {params.sessions}"
        " --out {output.png:q} 2> {log:q}"


rule report_growth:
    """Radius and ripeness over the season of a seeded sample of tracks."""
    input:
        fruits="results/growth/fruits.csv",
        code=code_of("commands/report/growth.py"),
    output:
        png=report("results/report/growth_tracks.png", caption="../workflow/report/growth_tracks.rst",
                   category="Growth", labels={"figure": "growth curves"}),
    log:
        "results/logs/report_growth/growth_tracks.log",
    params:
        settings=step_settings("report.growth_tracks"),
        seed=config["seed"],
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "fruitpipe report growth --fruits {input.fruits:q} --settings {params.settings:q} --seed {params.seed}"
        " --out {output.png:q} 2> {log:q}"


rule report_fruit_counts:
    """Fruit per session: seen before, new, disappeared, ripe."""
    input:
        weekly="results/growth/weekly.csv",
        code=code_of("commands/report/weekly.py"),
    output:
        png=report("results/report/fruit_counts.png", caption="../workflow/report/fruit_counts.rst",
                   category="Growth", labels={"figure": "fruit per session"}),
    log:
        "results/logs/report_fruit_counts/fruit_counts.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "fruitpipe report weekly --weekly {input.weekly:q} --out {output.png:q} 2> {log:q}"


rule report_matches:
    """Top-down pictures of a row section with one pair's match decisions, one per matcher (the fruit,
    the scan and the tie to ground truth read once), judged against ground truth."""
    input:
        unpack(report_match_inputs),
        code=code_of("commands/report/matches.py"),
    output:
        pictures=[report(f"results/report/matches/{method}/{{instances}}/{{session}}.png",
                         caption="../workflow/report/matches.rst", category="Matches between sessions",
                         subcategory="{instances}", labels={"method": method, "session": "{session}"})
                  for method in REPORT_MATCH_METHODS],
    log:
        "results/logs/report_matches/{instances}/{session}.log",
    params:
        options=report_match_args,
    threads: 1
    resources:
        mem_mb=lambda wildcards, input: max(2000, int(4 * input.size_mb)),
        runtime=5,
    shell:
        "fruitpipe report matches --previous-fruits {input.previous:q} --current-fruits {input.current:q}"
        " --points {input.points:q} --instances {wildcards.instances} --session {wildcards.session}"
        " {params.options} 2> {log:q}"
