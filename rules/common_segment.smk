# Python only, for rules/segment.smk: the segment section's sessions, targets and settings.

SEGMENT = config["segment"]
SEGMENTERS = ["minkpanoptic", "classical"]
SEGMENT_TRAIN = [s for s in sessions_with_role("train") if is_labelled(s)]
SEGMENT_VAL = [s for s in sessions_with_role("val") if is_labelled(s)]
CLASSICAL_TUNE = SEGMENT_VAL or SEGMENT_TRAIN  # the classical rules are tuned on val, else train
SEGMENT_SCORED = [s for s in SESSIONS.index if is_labelled(s)]


SEGMENT_PRESET = f"segment.presets.{SEGMENT['preset']}"
if SEGMENT["preset"] not in SEGMENT["presets"]:
    raise WorkflowError(f"config segment.preset: unknown preset {SEGMENT['preset']!r}"
                        f" (have: {', '.join(SEGMENT['presets'])})")


def self_train_epochs():
    """segment_infer's --self-train-epochs: config segment.self_train_epochs when segment.self_train
    is on, or is auto and the segmenter is the shipped one as it is (models.segmenter resolved to
    pretrained: no label of the row taught it anything); else 0, one pass."""
    choice = SEGMENT["self_train"]
    on = MODEL_CHOICE["segmenter"] == "pretrained" if choice == "auto" else choice
    return SEGMENT["self_train_epochs"] if on else 0


def segment_metric_files(wildcards):
    require_labels("results/segmentation_metrics.csv")
    return expand("results/metrics/segmentation/{session}.csv", session=SEGMENT_SCORED)


def segment_targets():
    """Every segmenter's fruit of every session, and the scores when a session is labelled."""
    targets = expand("results/fruits/{segmenter}/{session}.parquet", segmenter=SEGMENTERS, session=SESSIONS.index)
    return targets + (["results/segmentation_metrics.csv"] if SEGMENT_SCORED else [])
