# Settings and input functions of rules/register.smk (Python only: Snakemake's lint wants
# rule files free of function definitions). The Snakefile includes it after rules/common.smk.

REGISTRATION = config.get("registration", {})
REGISTRATION_REFERENCE = REGISTRATION.get("reference", "first")
if REGISTRATION_REFERENCE not in ("first", "previous"):
    raise WorkflowError(f"config registration.reference: {REGISTRATION_REFERENCE!r} is not 'first' or 'previous'")
# Knobs of the estimate, passed to every session's job as `--name value` (same for all).
REGISTRATION_KNOBS = [
    "voxel_size", "coarse_voxel_size", "fruit_clearance", "coarse", "method", "max_correspondence",
    "min_fitness", "max_rmse", "ransac_iterations", "ransac_confidence", "icp_iterations",
]


def registration_transform(session):
    """The session's transform: the sheet's value, or the config default for an empty cell."""
    return SESSIONS.loc[session, "transform"] or str(REGISTRATION.get("transform", "none"))


def registration_reference(session):
    """The session that `icp` registers this one onto; None for the reference itself."""
    if registration_transform(session) != "icp":
        return None
    reference = SESSIONS.index[0] if REGISTRATION_REFERENCE == "first" else previous_session(session)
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


def registration_settings():
    """The estimate's knobs from the config section, as `--name value` options."""
    return " ".join(f"--{knob.replace('_', '-')} {shlex.quote(str(REGISTRATION[knob]))}"
                    for knob in REGISTRATION_KNOBS if knob in REGISTRATION)


def register_targets():
    """Every session's aligned points and its registration report."""
    return expand("results/points/{session}.parquet", session=SESSIONS.index) + expand(
        "results/registration/{session}.json", session=SESSIONS.index)
