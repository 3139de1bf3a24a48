# Python only, for rules/segment.smk: the segment section's sessions, targets and settings.

SEGMENT = config["segment"]
SEGMENTERS = ["minkpanoptic", "classical"]
SEGMENT_TRAIN = sessions_with_role("train")
SEGMENT_VAL = sessions_with_role("val")
SEGMENT_SCORED = [s for s in SESSIONS.index if is_labelled(s)]


SEGMENT_PRESET = f"segment.presets.{SEGMENT['preset']}"
if SEGMENT["preset"] not in SEGMENT["presets"]:
    raise WorkflowError(f"config segment.preset: unknown preset {SEGMENT['preset']!r}"
                        f" (have: {', '.join(SEGMENT['presets'])})")


def segment_targets():
    """Every segmenter's fruit of every session, and the scores when a session is labelled."""
    targets = expand("results/fruits/{segmenter}/{session}.parquet", segmenter=SEGMENTERS, session=SESSIONS.index)
    return targets + (["results/segmentation_metrics.csv"] if SEGMENT_SCORED else [])
