# The synthetic season (the embedded demo): one job writes every session of it, because
# the sessions share their fruit. It exists only when the sheet names files under the
# synth out_dir, and its outputs are exactly those files, so a sheet that expects a file
# the preset does not write fails at this job.

if synth_outputs("scan"):

    rule synth:
        """Write the synthetic scans and sidecar labels the sessions sheet names."""
        input:
            code=code_of("commands/synth.py"),
        output:
            scans=synth_outputs("scan"),
            labels=synth_outputs("labels"),
        log:
            "results/logs/synth/season.log",
        benchmark:
            "results/benchmarks/synth/season.tsv"
        params:
            # the seed too: a family member's seed is its name, so the step picks which applies
            settings=step_settings("seed", "synth"),
            out_dir=lambda wildcards: SYNTH_DIR,
        threads: 1
        resources:
            mem_mb=4000,
            runtime=30,
        shell:
            "fruitpipe synth --settings {params.settings:q}"
            " --out-dir {params.out_dir:q} 2> {log:q}"
