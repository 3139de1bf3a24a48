# Input functions of rules/register.smk (Python only: Snakemake's lint wants rule files free
# of function definitions). The Snakefile includes it after rules/common.smk.


def registration_transform(session):
    """The session's transform: the sheet's value, or the config default for an empty cell."""
    return SESSIONS.loc[session, "transform"] or str(config["registration"]["transform"])


def registration_reference(session):
    """The session that `icp` registers this one onto; None for the reference itself."""
    if registration_transform(session) != "icp":
        return None
    first = config["registration"]["reference"] == "first"
    reference = SESSIONS.index[0] if first else previous_session(session)
    return None if reference in (None, session) else reference


def registration_inputs(wildcards):
    """The reference's aligned points (icp) or the matrix file, as named inputs."""
    reference = registration_reference(wildcards.session)
    if reference is not None:
        return {"reference": f"results/points/{reference}.parquet"}
    transform = registration_transform(wildcards.session)
    return {} if transform in ("icp", "none") else {"matrix": transform}


def registration_args(wildcards):
    """The session-specific options of `fruitpipe register`."""
    args = ["--session", wildcards.session, "--transform", registration_transform(wildcards.session)]
    reference = registration_reference(wildcards.session)
    if reference is not None:
        args += ["--reference", f"results/points/{reference}.parquet", "--reference-session", reference]
    return " ".join(shlex.quote(arg) for arg in args)


def register_targets():
    """Every session's aligned points and its registration report."""
    return expand("results/points/{session}.parquet", session=SESSIONS.index) + expand(
        "results/registration/{session}.json", session=SESSIONS.index)
