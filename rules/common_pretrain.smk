# Python for rules/pretrain.smk: the family members the shipped models learn from.
#
#   PRETRAIN_MEMBERS           {member seed (text): role}, train members first.
#   pretrain_sessions(member)  the member's planned sessions (fruitpipe.synth PlannedSession).
#   pretrain_points(role, every=1)   point tables of the members of a role (every n-th session).
#   pretrain_pairs(side, what, role="train")  points, ground-truth fruit or tied predicted fruit
#                                    ("points" | "fruits" | "tied") of one side of every
#                                    consecutive pair of the role's members (side 0 = previous).
#   matcher_pairs(side, table)       the matcher's pairs, "points" or "fruits" of one side: every
#                                    train pair on ground-truth fruit, and again on tied predicted
#                                    fruit when pretrain.tied_pairs is on.
#   pretrain_settings(section)       the --settings of a pretraining step: the config's sections
#                                    with the pretrain section's epochs / steps.

from fruitpipe.synth.family import member_params
from fruitpipe.synth.params import planned_sessions, with_overrides

PRETRAIN = config["pretrain"]
PRETRAIN_MEMBERS = {str(m): "train" for m in PRETRAIN["train_members"]}
PRETRAIN_MEMBERS.update({str(m): "tune" for m in PRETRAIN["tune_members"]})


@functools.cache
def pretrain_sessions(member):
    params, _ = member_params(member, PRETRAIN_MEMBERS[member], PRETRAIN["preset"])
    return planned_sessions(with_overrides(params, PRETRAIN["overrides"]))


def pretrain_scan(wildcards):
    """The scan of one member's session, inside the folder its synth job writes."""
    planned = {s.name: s for s in pretrain_sessions(wildcards.member)}[wildcards.week]
    return f"results/pretrain/seasons/{wildcards.member}/{planned.name}.{planned.format}"


def pretrain_labels(wildcards):
    """The ingest option for the session's ground truth (E57 has a sidecar, the others embed it)."""
    scan = pretrain_scan(wildcards)
    return f"--labels {shlex.quote(scan[:-4] + '.labels.parquet')}" if scan.endswith(".e57") else "--labels embedded"


def pretrain_points(role, every=1):
    return [f"results/pretrain/points/{m}/{s.name}.parquet"
            for m, r in PRETRAIN_MEMBERS.items() if r == role for s in pretrain_sessions(m)[::every]]


def pretrain_pairs(side, what, role="train"):
    return [f"results/pretrain/{what}/{m}/{pair[side].name}.parquet"
            for m, r in PRETRAIN_MEMBERS.items() if r == role
            for pair in zip(pretrain_sessions(m)[:-1], pretrain_sessions(m)[1:])]


def matcher_pairs(side, table):
    sources = ["fruits", "tied"] if PRETRAIN["tied_pairs"] else ["fruits"]
    if table == "points":
        return pretrain_pairs(side, "points") * len(sources)
    return [path for what in sources for path in pretrain_pairs(side, what)]


def pretrain_settings(*keys):
    """step_settings(*keys) with the pretrain section's training length applied."""
    return with_training_length(step_settings(*keys), PRETRAIN["segment_epochs"], PRETRAIN["matcher_steps"])
