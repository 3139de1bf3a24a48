# Python for rules/matcher.smk (the learned matcher): its settings and input functions.
#
#   matcher_training((side, what)) points or ground-truth fruit of one side of every
#                                  training pair (side 0 = previous, 1 = current).
#   previous_gt_descriptors(wc)    descriptors of the previous session's ground truth.

def matcher_training(kind):
    """Points or ground-truth fruit of one side of every training pair."""
    def inputs(wildcards):
        pairs = training_pairs()
        if not pairs:
            raise WorkflowError("training the matcher needs a labelled train/val session pair")
        side, what = kind
        folder = "results/points" if what == "points" else "results/fruits/ground_truth"
        return [f"{folder}/{pair[side]}.parquet" for pair in pairs]
    return inputs


def previous_gt_descriptors(wildcards):
    previous = previous_session(wildcards.session)
    if previous is None or not is_labelled(previous):
        raise WorkflowError(f"session {wildcards.session}: no labelled previous session to match against")
    return f"results/descriptors/ground_truth/{previous}.parquet"
