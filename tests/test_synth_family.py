"""The family of synthetic seasons: deterministic draws, disjoint roles, documented ranges, real files."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from fruitpipe.cli import main
from fruitpipe.errors import FruitpipeError
from fruitpipe.io.read import read_scan
from fruitpipe.synth import PRESETS, SynthParams, generate_season, write_season
from fruitpipe.synth.family import DRAWS, ROLE_SEEDS, draw_params, member_params, role_of, role_seeds

MEMBER, ROLE = 300004, "test"  # a five-week test member, quick at the tiny size
N_DRAWS = 200


def _elements(value) -> list[float]:
    return [float(v) for v in value] if isinstance(value, tuple) else [float(value)]


def _inside(draw, value) -> bool:
    values = _elements(value)
    bounds = draw.bounds * len(values) if len(draw.bounds) == 1 else draw.bounds
    return len(bounds) == len(values) and all(lo <= v <= hi for v, (lo, hi) in zip(values, bounds))


@pytest.fixture(scope="module")
def member_dir(tmp_path_factory) -> Path:
    """The tiny test member written by the CLI, with its sheet."""
    out = tmp_path_factory.mktemp("member")
    args = ["synth", "--preset", "tiny", "--family-member", str(MEMBER), "--family-role", ROLE]
    assert main([*args, "--out-dir", str(out), "--sheet", str(out / "sessions.tsv")]) == 0
    return out


def test_draws_are_deterministic_per_seed_and_differ_between_seeds():
    first, again = draw_params(100_000, "train"), draw_params(100_000, "train")
    assert first == again
    others = [draw_params(seed, "train") for seed in role_seeds("train", 5)[1:]]
    for other in others:
        changed = [d.field for d in DRAWS if getattr(other, d.field) != getattr(first, d.field)]
        assert len(changed) >= len(DRAWS) - 2, changed  # only integer-valued draws may coincide
    assert len({p.n_sessions for p in [first, *others]}) >= 2


def test_roles_are_disjoint_and_a_seed_of_another_role_is_refused(tmp_path, capsys):
    ranges = list(ROLE_SEEDS.values())
    assert all(set(a).isdisjoint(b) for i, a in enumerate(ranges) for b in ranges[i + 1 :])
    for role in ROLE_SEEDS:
        assert {role_of(seed) for seed in role_seeds(role, 20)} == {role}
    with pytest.raises(FruitpipeError, match="is a test seed, not a train one"):
        draw_params(MEMBER, "train")
    with pytest.raises(FruitpipeError, match="is no member"):
        draw_params(7, "train")
    with pytest.raises(FruitpipeError, match="unknown family role"):
        draw_params(MEMBER, "val")
    with pytest.raises(FruitpipeError, match="not a tune one"):
        member_params("demo", "tune")
    out = tmp_path / "out"
    args = ["synth", "--preset", "tiny", "--out-dir", str(out)]
    assert main([*args, "--family-member", str(MEMBER), "--family-role", "tune"]) == 2
    error = capsys.readouterr().err.strip()
    assert "family seed 300004 is a test seed, not a tune one" in error and "\n" not in error
    assert main([*args, "--family-member", str(MEMBER)]) == 2
    assert main([*args, "--family-member", str(MEMBER), "--family-role", ROLE, "--seed", "1"]) == 2
    assert not out.exists()


def test_every_draw_lies_in_its_documented_range_and_the_range_is_used():
    names = {f.name for f in fields(SynthParams)}
    assert len({d.field for d in DRAWS}) == len(DRAWS) and {d.field for d in DRAWS} <= names
    seeds = [s for role in ROLE_SEEDS for s in role_seeds(role, N_DRAWS // len(ROLE_SEEDS) + 1)][:N_DRAWS]
    members = [draw_params(seed, role_of(seed)) for seed in seeds]
    for draw in DRAWS:
        values = [getattr(p, draw.field) for p in members]
        outside = [v for v in values if not _inside(draw, v)]
        assert not outside, (draw.field, draw.bounds, outside[:3])
        # the draws spread over the range (of each element, or of all of a schedule's), not a corner
        spread = [[x for v in values for x in _elements(v)]] if len(draw.bounds) == 1 else zip(*values)
        for seen, (lo, hi) in zip(spread, draw.bounds):
            assert max(seen) - min(seen) >= 0.5 * (hi - lo), (draw.field, min(seen), max(seen))
    assert {p.n_sessions for p in members} == {5, 6, 7, 8}
    for p in members:
        transitions = p.n_sessions - 1
        assert len(p.growth_speed) == len(p.ripening_speed) == len(p.harvest_rates) == transitions
        assert (p.row_length, p.oversampling, p.roles) == (
            PRESETS["demo"].row_length,
            3.0,
            PRESETS["demo"].roles,
        )


def test_the_demo_is_a_member_inside_every_range_but_its_length():
    assert member_params("demo", "test") == (PRESETS["demo"], 0)
    assert member_params("demo", "test", "tiny") == (PRESETS["tiny"], 0)
    outside = [d.field for d in DRAWS if not _inside(d, getattr(PRESETS["demo"], d.field))]
    assert outside == ["n_sessions"]  # the demo has 4 sessions, family seasons 5-8


def test_a_tiny_member_is_its_preset_size_and_otherwise_the_full_member():
    full, tiny = draw_params(MEMBER, ROLE), draw_params(MEMBER, ROLE, "tiny")
    assert tiny.row_length == PRESETS["tiny"].row_length
    ratio = PRESETS["tiny"].angular_step_deg / PRESETS["demo"].angular_step_deg
    assert tiny.angular_step_deg == pytest.approx(full.angular_step_deg * ratio)
    same = [d.field for d in DRAWS if getattr(tiny, d.field) == getattr(full, d.field)]
    assert len(same) == len(DRAWS) - 2


def test_a_tiny_member_writes_readable_scans_of_five_to_eight_weeks_the_same_every_time(member_dir, tmp_path):
    rows = [line.split("\t") for line in (member_dir / "sessions.tsv").read_text().splitlines()]
    header, rows = rows[0], rows[1:]
    assert 5 <= len(rows) <= 8 and len(rows) == draw_params(MEMBER, ROLE).n_sessions
    column = {name: header.index(name) for name in ("scan", "labels")}
    fruit_ids = set()
    for row in rows:
        out = tmp_path / f"{Path(row[column['scan']]).stem}.parquet"
        assert (
            main(["ingest", row[column["scan"]], "--labels", row[column["labels"]], "--out", str(out)]) == 0
        )
        table = read_scan(row[column["scan"]], row[column["labels"]])
        assert len(table.xyz) > 1000 and table.instance is not None
        fruit_ids |= set(np.unique(table.instance[table.instance > 0]).tolist())
    assert len(fruit_ids) > 20
    # the same member again, from Python: the same files (E57 compared by content: it holds a GUID)
    again = tmp_path / "again"
    write_season(generate_season(*member_params(str(MEMBER), ROLE, "tiny")), again)
    for path in sorted(member_dir.iterdir()):
        if path.suffix == ".e57":
            a, b = read_scan(str(path)), read_scan(str(again / path.name))
            assert np.array_equal(a.xyz, b.xyz) and np.array_equal(a.rgb, b.rgb), path.name
        elif path.name != "sessions.tsv":
            assert path.read_bytes() == (again / path.name).read_bytes(), path.name
