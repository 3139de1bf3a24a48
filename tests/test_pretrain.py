"""`snakemake pretrain`: the shipped models are trained on family members and installed with a
model card each, reproducibly; the workflow never plans to retrain them. Run for real at the
tiny preset (one train and one tune member, a few training steps) into a folder of the test's."""

from __future__ import annotations

import hashlib
import json

import pytest
import torch
from conftest import REPO, planned_jobs, run_snakemake, write_config

from fruitpipe.matcher.model import load_model
from fruitpipe.segment.train import load_checkpoint
from fruitpipe.synth.family import draw_params
from fruitpipe.synth.params import planned_sessions

MODELS = ["segmenter.pt", "classical.json", "matcher.pt", "nn_threshold.json"]


@pytest.mark.parametrize("name", MODELS)
def test_every_shipped_model_card_names_its_file_as_it_is(name):
    shipped = REPO / "models" / name
    card = shipped.with_suffix(".md").read_text()
    assert f"| sha256 | `{hashlib.sha256(shipped.read_bytes()).hexdigest()}` |" in card
    assert f"| file | `{name}`, {shipped.stat().st_size:,} bytes |" in card


def tiny_pretrain(out_dir) -> dict:
    return {
        "preset": "tiny",
        "overrides": {"n_sessions": 3},  # two pairs: the predicted-fruit pairs segment each session
        "train_members": [100001],
        "tune_members": [200001],
        "segment_epochs": 1,
        "matcher_steps": 3,
        "tied_pairs": True,
        "out_dir": str(out_dir),
    }


def test_the_default_pretraining_plans_its_members_and_one_job_per_model(tiny_season, tmp_path):
    write_config(tmp_path, tiny_season / "sessions.tsv")
    jobs = planned_jobs(tmp_path, "pretrain")
    assert jobs["pretrain_synth"] == 10  # eight train members and two tune members (config/config.yaml)
    assert jobs["pretrain_ingest"] == jobs["pretrain_gt_fruits"] >= 10 * 5  # seasons of 5-8 weeks
    for rule in ("pretrain_segmenter", "pretrain_classical", "pretrain_matcher", "pretrain_nn", "pretrain"):
        assert jobs[rule] == 1
    assert "pretrain_infer" not in jobs and "pretrain_tie" not in jobs  # tied_pairs is off by default
    write_config(tmp_path, tiny_season / "sessions.tsv", pretrain={"tied_pairs": True})
    jobs = planned_jobs(tmp_path, "pretrain")
    train_sessions = sum(len(planned_sessions(draw_params(seed, "train"))) for seed in range(100001, 100009))
    assert jobs["pretrain_infer"] == jobs["pretrain_tie"] == train_sessions  # the matcher's predicted fruit


def test_pretraining_installs_reproducible_models_with_cards(tiny_season, tmp_path):
    out = tmp_path / "models"
    # min_confidence 0: the tiny network is unsure of every segment, and the tied pairs need some.
    segment = {"preset": "tiny", "classical": {"n_trials": 4}, "min_confidence": 0}
    write_config(tmp_path, tiny_season / "sessions.tsv", pretrain=tiny_pretrain(out), segment=segment)
    run_snakemake(tmp_path, "pretrain", timeout=900)
    record = json.loads((tmp_path / "results" / "pretrain" / "installed.json").read_text())
    assert sorted(record) == sorted(MODELS)
    for name in MODELS:
        card = (out / name).with_suffix(".md").read_text()
        assert (
            record[name]["sha256"] in card
            and "[100001] (role train)" in card
            and "[200001] (role tune)" in card
        )
        assert "## Resolved settings" in card and "source digest" in card
    _, cfg, _ = load_checkpoint(str(out / "segmenter.pt"))
    assert cfg.model.voxel_size == 0.01  # the tiny preset's network
    load_model(out / "matcher.pt")
    pairs = json.loads((tmp_path / "results" / "pretrain" / "models" / "matcher.json").read_text())["pairs"]
    folders = [pair["current"].split("/")[2] for pair in pairs]
    assert folders == ["fruits"] * (len(pairs) // 2) + ["tied"] * (len(pairs) // 2)  # every pair twice
    # The same seeds and settings give the same models: retrain and reinstall.
    first = {name: weights(out / name) for name in ("segmenter.pt", "matcher.pt")}
    for path in (tmp_path / "results" / "pretrain" / "models").iterdir():
        path.unlink()
    run_snakemake(tmp_path, "pretrain", timeout=900)
    again = json.loads((tmp_path / "results" / "pretrain" / "installed.json").read_text())
    for name in ("classical.json", "nn_threshold.json"):
        assert again[name]["sha256"] == record[name]["sha256"], name
    for name, state in first.items():
        retrained = weights(out / name)
        assert state.keys() == retrained.keys() and all(torch.equal(state[k], retrained[k]) for k in state), (
            name
        )


def weights(path) -> dict[str, torch.Tensor]:
    """A checkpoint's weights (its other fields hold the training's wall time)."""
    return torch.load(path, map_location="cpu", weights_only=True)["state_dict"]


@pytest.mark.parametrize("choice", ["train", "finetune"])
def test_an_unlabelled_sheet_cannot_train(tiny_season, tmp_path, choice):
    sheet = tmp_path / "sheet.tsv"
    (tmp_path / "x.ply").write_bytes(b"")
    sheet.write_text(f"session\tdate\tscan\nw1\t2026-03-02\t{tmp_path / 'x.ply'}\n")
    write_config(
        tmp_path, sheet, models={"segmenter": choice, "classical": "auto", "matcher": "auto", "nn": "auto"}
    )
    proc = run_snakemake(tmp_path, "--dry-run", check=False)
    assert proc.returncode != 0
    assert (
        f"config models.segmenter: {choice} needs labelled train sessions in {sheet}"
        in proc.stdout + proc.stderr
    )
