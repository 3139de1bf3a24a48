# Python only, for rules/segment.smk: the segment section's sessions, code and settings.

SEGMENT = config["segment"]
SEGMENTERS = ["minkpanoptic", "classical"]
SEGMENT_TRAIN = sessions_with_role("train")
SEGMENT_VAL = sessions_with_role("val")
SEGMENT_SCORED = [s for s in SESSIONS.index if is_labelled(s)]
SEGMENT_CODE = code("segment", "commands/segment.py", "torch_setup.py", "geometry/tiles.py",
                    "geometry/voxelize.py", "metrics/panoptic.py", "sparse", "io/points.py", "io/fruits.py",
                    "io/instances.py")


def segment_preset():
    """The selected preset's blocks as JSON (only what training reads)."""
    name = SEGMENT.get("preset", "cpu")
    if name not in SEGMENT["presets"]:
        raise WorkflowError(f"config segment.preset: unknown preset {name!r}")
    return json.dumps(SEGMENT["presets"][name], sort_keys=True)


def segment_infer_settings():
    """The preset's infer block: tiles and stitching may change without retraining."""
    preset = SEGMENT["presets"][SEGMENT.get("preset", "cpu")]
    return json.dumps({k: v for k, v in preset.get("infer", {}).items()
                       if k in ("tile_width", "tile_overlap", "seam_margin", "min_cluster_points")},
                      sort_keys=True)
