# Register: move each session's ingested points into the reference session's frame.
#
# The sheet's `transform` says how (empty = the config default `registration.transform`):
# `none` keeps the points as they are, a matrix file applies it, `icp` estimates it onto the
# reference: the first session by date (`registration.reference: first`; adding a session
# registers only that session) or the one before it (`previous`; a change to one session
# then re-registers every later `icp` session, since each depends on its predecessor).

rule register:
    """Align results/ingested/{session}.parquet onto the reference -> results/points/{session}.parquet."""
    input:
        unpack(registration_inputs),
        points="results/ingested/{session}.parquet",
        code=code_of("commands/register.py"),
    output:
        points="results/points/{session}.parquet",
        report="results/registration/{session}.json",
    log:
        "results/logs/register/{session}.log",
    benchmark:
        "results/benchmarks/register/{session}.tsv"
    params:
        session_args=registration_args,
        settings=step_settings("registration"),
        seed=config["seed"],
    threads: 2
    resources:
        # open3d's clouds and KD-trees: ~6x the two point tables' Parquet size in memory.
        mem_mb=lambda wildcards, input: max(2000, int(6 * input.size_mb)),
        runtime=lambda wildcards, input: max(10, int(input.size_mb / 50)),
    shell:
        "OMP_NUM_THREADS={threads} fruitpipe register {input.points:q} {params.session_args}"
        " --settings {params.settings:q}"
        " --seed {params.seed} --out-points {output.points:q} --out-json {output.report:q} 2> {log:q}"
