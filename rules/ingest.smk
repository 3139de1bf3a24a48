# Ingest: one scan (E57, PLY, LAS or LAZ) and its labels -> the session's point table.

rule ingest:
    """Read a session's scan (and ground truth) into results/points/{session}.parquet."""
    input:
        scan=scan_file,
        labels=labels_inputs,
        code=code_of("commands/ingest.py"),
    output:
        points="results/ingested/{session}.parquet",
    log:
        "results/logs/ingest/{session}.log",
    benchmark:
        "results/benchmarks/ingest/{session}.tsv"
    params:
        labels=labels_args,
        units=lambda wildcards: SESSIONS.loc[wildcards.session, "units"],
    threads: 1
    resources:
        # The point table in memory is ~40 bytes a point; scans store ~15-30 bytes a point.
        mem_mb=lambda wildcards, input: max(2000, int(8 * input.size_mb)),
        runtime=lambda wildcards, input: max(10, int(input.size_mb / 100)),
    shell:
        # The log's warnings (e.g. a scan whose size suggests other units) also reach the terminal.
        "fruitpipe ingest {input.scan:q} {params.labels} --units {params.units} --out {output.points:q}"
        " 2> {log:q} && (grep ' WARNING ' {log:q} >&2 || true)"
