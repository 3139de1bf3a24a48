# Which model each stage uses (config `models`, docs/models.md), and the shipped ones.
#
#   MODEL_CHOICE[stage]        pretrained | finetune | train | path, with auto resolved: finetune
#                              when the sheet has the labelled sessions the stage learns from,
#                              else pretrained. Stages: segmenter, classical, matcher, nn.
#   model_file(stage)          input function: the model a stage's consumers read: the shipped file (pretrained),
#                              results/models/... (train, finetune) or the configured path.
#   shipped_model(stage)       the shipped file (models/ in the repository).
#   init_inputs(stage)         input function: [shipped file] when the stage fine-tunes, else [] (for input:).
#   init_args(stage)           "--init FILE" when the stage fine-tunes, else "" (for params:).
#   scratch_args()             "--scratch-epochs E --scratch-lr L" (the preset's) when the segmenter
#                              fine-tunes and models.finetune.segment_scratch is on, else "".
#   training_settings(stage, *keys)  step_settings(*keys), with models.finetune's training
#                              length when the stage fine-tunes.
#
# The shipped files are written by `snakemake pretrain` (rules/pretrain.smk) as a side effect
# of its install job (no job declares them as outputs), so a fresh clone never plans to retrain them.

MODEL_STAGES = ("segmenter", "classical", "matcher", "nn")
SHIPPED_MODELS = {
    "segmenter": "segmenter.pt",
    "classical": "classical.json",
    "matcher": "matcher.pt",
    "nn": "nn_threshold.json",
}
TRAINED_MODELS = {
    "segmenter": "results/models/segmenter.pt",
    "classical": "results/models/classical.json",
    "matcher": "results/models/matcher.pt",
    "nn": "results/models/nn_threshold.json",
}
MODEL_MODES = ("pretrained", "finetune", "train")
SHIPPED_DIR = REPO_DIR / config["pretrain"]["out_dir"]


def _learning_sessions(stage):
    """The labelled sessions (or pairs) a stage learns from; empty when the sheet has none."""
    if stage == "segmenter":
        return [s for s in sessions_with_role("train") if is_labelled(s)]
    if stage == "classical":
        return [s for s in sessions_with_role("val", "train") if is_labelled(s)]
    return training_pairs()


def shipped_model(stage):
    return str(SHIPPED_DIR / SHIPPED_MODELS[stage])


def _resolve(stage):
    """The mode of one stage, auto resolved; a mode the sheet cannot serve fails here, at parse."""
    choice = config["models"][stage]
    learns = bool(_learning_sessions(stage))
    if choice == "auto":
        choice = "finetune" if learns else "pretrained"
    if choice in ("finetune", "train") and not learns:
        what = "train sessions" if stage == "segmenter" else "val or train sessions" if stage == "classical" \
            else "train/val session pairs"
        raise WorkflowError(f"config models.{stage}: {choice} needs labelled {what} in {config['sessions']}")
    if choice not in MODEL_MODES and not os.path.isfile(choice):
        raise WorkflowError(f"config models.{stage}: {choice!r} is neither {', '.join(('auto',) + MODEL_MODES)}"
                            " nor an existing model file")
    return choice


MODEL_CHOICE = {stage: _resolve(stage) for stage in MODEL_STAGES}


def _shipped(stage):
    """The shipped file; asked for only by a job that needs it, so `pretrain` runs without it."""
    path = shipped_model(stage)
    if not os.path.isfile(path):
        raise WorkflowError(f"config models.{stage}: {MODEL_CHOICE[stage]} needs the shipped model {path},"
                            " which is missing (snakemake --cores 2 pretrain writes it)")
    return path


def model_file(stage):
    """An input function: the file the stage's consumers read."""
    def inputs(wildcards):
        choice = MODEL_CHOICE[stage]
        if choice == "pretrained":
            return _shipped(stage)
        return TRAINED_MODELS[stage] if choice in ("finetune", "train") else choice
    return inputs


def init_inputs(stage):
    """An input function: [the shipped file] when the stage fine-tunes, else []."""
    return lambda wildcards: [_shipped(stage)] if MODEL_CHOICE[stage] == "finetune" else []


def init_args(stage):
    return f"--init {shlex.quote(shipped_model(stage))}" if MODEL_CHOICE[stage] == "finetune" else ""


def scratch_args():
    """The preset's from-scratch length for the segmenter's rival training beside fine-tuning
    (models.finetune.segment_scratch), or ""."""
    if MODEL_CHOICE["segmenter"] != "finetune" or not config["models"]["finetune"]["segment_scratch"]:
        return ""
    preset = config["segment"]["presets"][config["segment"]["preset"]]["train"]
    return f"--scratch-epochs {int(preset['epochs'])} --scratch-lr {float(preset['lr'])!r}"


def training_settings(stage, *keys):
    """step_settings(*keys); a fine-tuning stage trains for models.finetune's length (and the
    segmenter at its lr) instead."""
    if MODEL_CHOICE[stage] != "finetune":
        return step_settings(*keys)
    budget = config["models"]["finetune"]
    return with_training_length(
        step_settings(*keys), budget["segment_epochs"], budget["matcher_steps"], budget["segment_lr"]
    )


def with_training_length(settings_json, segment_epochs, matcher_steps, segment_lr=None):
    """``--settings`` JSON with the segmenter's epochs (every preset) and the matcher's steps set;
    with ``segment_lr``, the segmenter's lr0 too (fine-tuning)."""
    settings = json.loads(settings_json)
    if "segment" in settings and "presets" in settings["segment"]:
        for preset in settings["segment"]["presets"].values():
            preset["train"]["epochs"] = segment_epochs
            if segment_lr is not None:
                preset["train"]["lr"] = segment_lr
    if "matcher" in settings:
        settings["matcher"]["train"]["steps"] = matcher_steps
    return json.dumps(settings, sort_keys=True)
