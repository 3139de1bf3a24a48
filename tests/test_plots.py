"""``fruitpipe report ...``: every figure from small hand-made tables, the decisions the match
pictures colour, and graceful output when pieces are missing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from fruitpipe.cli import main
from fruitpipe.io.fruits import write_fruits
from fruitpipe.io.matches import matches_frame, write_matches
from fruitpipe.metrics.reid import reid_counts
from fruitpipe.plots.growth import sample_tracks
from fruitpipe.plots.matches import decisions, outcomes
from fruitpipe.plots.tables import table_html

LEVELS = ["0.05", "0.10", "0.15", "0.20", "0.25", "0.30"]
DATES = ["2026-03-02", "2026-03-09", "2026-03-16", "2026-03-23"]
SESSIONS = ["week1", "week2", "week3", "week4"]


def plot(*args: object) -> int:
    return main(["report", *map(str, args)])


def assert_png(path: Path, min_width: int = 300, min_drawn: float = 0.01) -> np.ndarray:
    """A readable PNG of a sensible size with drawn (non-white) pixels; returns its RGB pixels."""
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(path) as image:
        image.verify()
    with Image.open(path) as image:
        pixels = np.asarray(image.convert("RGB"))
    height, width, _ = pixels.shape
    assert width >= min_width and height >= 150, pixels.shape
    drawn = np.any(pixels < 230, axis=2).mean()
    assert min_drawn < drawn < 0.95, drawn
    return pixels


def reid_rows(levels: list[str] = LEVELS, predicted: bool = True) -> pd.DataFrame:
    rows = []
    for method, base in (("nn", 60.0), ("riccardi", 45.0), ("attention", 80.0)):
        for protocol, drop in (("reference", 0.0), ("strict", 10.0)):
            for session in ("week3", "all"):
                rows.append(
                    dict(
                        method=method,
                        instances="ground_truth",
                        level="GT",
                        session=session,
                        protocol=protocol,
                        iou_mode="none",
                        CM=8,
                        MM=1,
                        FM=1,
                        TN=3,
                        FN=1,
                        F1p=base + 5,
                        F1n=base - 5,
                        mF1=base,
                    )
                )
                for k, level in enumerate(levels if predicted else []):
                    value = base - drop - 4 * k
                    rows.append(
                        dict(
                            method=method,
                            instances="minkpanoptic",
                            level=level,
                            session=session,
                            protocol=protocol,
                            iou_mode="points",
                            CM=7,
                            MM=1,
                            FM=1,
                            TN=3,
                            FN=2,
                            F1p=value + 3,
                            F1n=value - 3,
                            mF1=value,
                        )
                    )
    return pd.DataFrame(rows)


@pytest.fixture()
def tables(tmp_path: Path) -> dict[str, Path]:
    paths = {name: tmp_path / f"{name}.csv" for name in ("reid", "segmentation", "fruits", "weekly")}
    reid_rows().to_csv(paths["reid"], index=False)
    pd.DataFrame(
        [
            dict(session=s, method=m, **{"class": c}, IoU=70.0, RQ=q, SQ=90.0, PQ=q * 0.9)
            for s in SESSIONS
            for m, q in (("minkpanoptic", 80.0), ("classical", 50.0))
            for c in ("fruit", "background", "average")
        ]
    ).to_csv(paths["segmentation"], index=False)
    pd.DataFrame(
        [
            dict(
                track_id=t,
                session=s,
                date=d,
                radius_mm=8.0 + 2 * i + t % 3,
                ripeness_index=min(1.0, 0.1 + 0.25 * i),
            )
            for t in range(1, 21)
            for i, (s, d) in enumerate(zip(SESSIONS, DATES))
            if (t + i) % 5
        ]
    ).to_csv(paths["fruits"], index=False)
    pd.DataFrame(
        {
            "session": SESSIONS,
            "date": DATES,
            "fruit_count": [20, 21, 19, 22],
            "new": [20, 3, 1, 4],
            "disappeared": [0, 2, 3, 1],
            "mean_radius_mm": [9.0, 10, 11, 12],
            "mean_volume_cm3": [3.0, 4, 5, 6],
            "ripe_count": [0, 2, 7, 12],
        }
    ).to_csv(paths["weekly"], index=False)
    return paths


@pytest.mark.parametrize(
    "figure, option, table",
    [
        ("reid-radar", "--metrics", "reid"),
        ("reid-levels", "--metrics", "reid"),
        ("segmentation", "--metrics", "segmentation"),
        ("growth", "--fruits", "fruits"),
        ("weekly", "--weekly", "weekly"),
    ],
)
def test_each_figure_writes_a_drawn_png(tables, tmp_path, figure, option, table):
    out = tmp_path / f"{figure}.png"
    assert plot(figure, option, tables[table], "--out", out) == 0
    assert_png(out)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary file left


def test_figures_are_byte_identical_on_a_rerun(tables, tmp_path):
    for name in ("a", "b"):
        assert plot("reid-radar", "--metrics", tables["reid"], "--out", tmp_path / f"radar_{name}.png") == 0
        assert (
            plot(
                "growth", "--fruits", tables["fruits"], "--seed", 3, "--out", tmp_path / f"growth_{name}.png"
            )
            == 0
        )
    assert (tmp_path / "radar_a.png").read_bytes() == (tmp_path / "radar_b.png").read_bytes()
    assert (tmp_path / "growth_a.png").read_bytes() == (tmp_path / "growth_b.png").read_bytes()


def test_missing_pieces_give_labelled_figures_not_errors(tmp_path):
    gt_only = tmp_path / "gt_only.csv"
    reid_rows(predicted=False).to_csv(gt_only, index=False)  # no predicted instances: radar of the 3 scores
    empty_seg = tmp_path / "seg.csv"
    empty_seg.write_text("session,method,class,IoU,RQ,SQ,PQ\n")
    one_week = tmp_path / "fruits.csv"  # no track seen twice
    pd.DataFrame(
        {
            "track_id": [1, 2],
            "session": "week1",
            "date": DATES[0],
            "radius_mm": [9.0, 10.0],
            "ripeness_index": [0.2, 0.3],
        }
    ).to_csv(one_week, index=False)
    assert plot("reid-radar", "--metrics", gt_only, "--out", tmp_path / "radar.png") == 0
    assert plot("reid-levels", "--metrics", gt_only, "--out", tmp_path / "levels.png") == 0
    assert plot("segmentation", "--metrics", empty_seg, "--out", tmp_path / "seg.png") == 0
    assert plot("growth", "--fruits", one_week, "--out", tmp_path / "growth.png") == 0
    for name in ("radar", "levels", "seg", "growth"):
        assert_png(tmp_path / f"{name}.png", min_width=200, min_drawn=0.001)


def test_a_table_without_a_needed_column_is_a_one_line_error(tmp_path, capsys):
    bad = tmp_path / "reid.csv"
    bad.write_text("method,level\nnn,GT\n")
    out = tmp_path / "radar.png"
    assert plot("reid-radar", "--metrics", bad, "--out", out) == 2
    message = capsys.readouterr().err.strip().splitlines()[-1]  # after the step's log lines
    assert message.startswith(f"fruitpipe report reid-radar: error: {bad}: missing columns")
    assert not out.exists()


def test_outcomes_agree_with_the_scores_counts():
    rng = np.random.default_rng(0)
    truth = rng.integers(0, 6, 500)
    chosen = np.where(rng.random(500) < 0.6, truth, rng.integers(0, 6, 500))
    labels = outcomes(truth, chosen)
    counts = reid_counts(truth, chosen)
    assert {k: int(np.sum(labels == k)) for k in counts} == counts
    assert list(outcomes([3, 3, 0, 3, 0], [3, 4, 2, 0, 0])) == ["CM", "MM", "FM", "FN", "TN"]


def fruit_table(ids: list[int], xy: list[tuple[float, float]], radius: float = 0.012) -> pd.DataFrame:
    n = len(ids)
    xy_array = np.asarray(xy, float).reshape(n, 2)
    return pd.DataFrame(
        {
            "fruit_id": np.asarray(ids, np.uint32),
            "x": xy_array[:, 0],
            "y": xy_array[:, 1],
            "z": np.full(n, 0.3),
            "radius": np.full(n, radius),
            "n_points": np.full(n, 50),
            "red": np.full(n, 200, np.float32),
            "green": np.full(n, 60, np.float32),
            "blue": np.full(n, 40, np.float32),
            "confidence": np.ones(n, np.float32),
        }
    )


def test_decisions_on_ground_truth_fruit_use_the_ids():
    previous_ids = np.array([1, 2, 3, 4])
    current = fruit_table([1, 2, 3, 4, 9], [(0.1 * i, 0.0) for i in range(5)])
    matches = matches_frame(np.array([1, 2, 3, 4, 9]), np.array([1, 3, -1, 4, 2], float))
    decided = decisions(previous_ids, current, current["fruit_id"].to_numpy(np.int64), matches)
    assert list(decided["outcome"]) == ["CM", "MM", "FN", "CM", "FM"]
    assert list(decided["true_previous"]) == [1, 2, 3, 4, 0]


def test_match_picture_of_predicted_fruit_ties_them_by_sphere_iou(tmp_path):
    # Previous ground truth 1, 2, 3 along the row; this session's ground truth 1, 2, 3, 7 (7 is new).
    gt_xy = [(0.1, 0.0), (0.3, 0.02), (0.5, -0.02), (0.7, 0.0)]
    write_fruits(tmp_path / "previous.parquet", fruit_table([1, 2, 3], gt_xy[:3]), {})
    write_fruits(tmp_path / "gt.parquet", fruit_table([1, 2, 3, 7], gt_xy), {})
    # Predicted fruit 11, 12, 13, 17 on the true ones (shifted 2 mm), 20 on nothing.
    predicted = fruit_table([11, 12, 13, 17, 20], [(x + 0.002, y) for x, y in gt_xy] + [(0.9, 0.05)])
    write_fruits(tmp_path / "predicted.parquet", predicted, {})
    write_matches(
        tmp_path / "matches.parquet",
        matches_frame(np.array([11, 12, 13, 17, 20]), np.array([1, 3, -1, -1, 2], float)),
    )
    out = tmp_path / "matches.png"
    code = plot(
        "matches",
        "--previous-fruits",
        tmp_path / "previous.parquet",
        "--current-fruits",
        tmp_path / "predicted.parquet",
        "--picture",
        "nn",
        tmp_path / "matches.parquet",
        out,
        "--instances",
        "classical",
        "--session",
        "week3",
        "--previous-session",
        "week2",
        "--gt-fruits",
        tmp_path / "gt.parquet",
        "--settings",
        '{"reid_eval": {"iou_mode": "sphere"}, "report": {"match_level": 0.1, "section_length": 0}}',
    )
    assert code == 0
    assert_png(out)
    # The same decisions, independently: 11->1 correct, 12->3 wrong, 13 missed, 17 and 20 new.
    from fruitpipe.metrics.association import sphere_iou_pairs, tie_predictions

    gt = fruit_table([1, 2, 3, 7], gt_xy)
    pairs = sphere_iou_pairs(
        gt[["x", "y", "z"]].to_numpy(),
        gt["radius"].to_numpy(),
        predicted[["x", "y", "z"]].to_numpy(),
        predicted["radius"].to_numpy(),
    )
    truth = tie_predictions(pairs, 5, 0.1, gt["fruit_id"].to_numpy())
    assert list(truth) == [1, 2, 3, 7, 0]
    decided = decisions(
        np.array([1, 2, 3]),
        predicted,
        truth,
        matches_frame(np.array([11, 12, 13, 17, 20]), np.array([1, 3, -1, -1, 2], float)),
    )
    assert list(decided["outcome"]) == ["CM", "MM", "FN", "TN", "FM"]


def test_match_picture_refuses_matches_to_unknown_fruit(tmp_path, capsys):
    # The second matcher's table is bad: neither picture is written.
    write_fruits(tmp_path / "previous.parquet", fruit_table([1, 2], [(0.1, 0.0), (0.2, 0.0)]), {})
    write_fruits(tmp_path / "current.parquet", fruit_table([1], [(0.1, 0.0)]), {})
    write_matches(tmp_path / "good.parquet", matches_frame(np.array([1]), np.array([1.0])))
    write_matches(tmp_path / "matches.parquet", matches_frame(np.array([1]), np.array([5.0])))
    first, out = tmp_path / "first.png", tmp_path / "m.png"
    assert (
        plot(
            "matches",
            "--previous-fruits",
            tmp_path / "previous.parquet",
            "--current-fruits",
            tmp_path / "current.parquet",
            "--picture",
            "priors",
            tmp_path / "good.parquet",
            first,
            "--picture",
            "nn",
            tmp_path / "matches.parquet",
            out,
            "--instances",
            "ground_truth",
            "--session",
            "b",
            "--previous-session",
            "a",
        )
        == 2
    )
    assert f"{tmp_path / 'matches.parquet'}: matches 1 fruit not in" in capsys.readouterr().err
    assert not out.exists() and not first.exists()


def test_growth_sample_is_seeded_and_skips_single_observations():
    fruits = pd.DataFrame(
        {"track_id": [1, 1, 2, 3, 3, 3, 4, 4], "session": ["a", "b", "a", "a", "b", "c", "b", "c"]}
    )
    assert sample_tracks(fruits, 10, seed=0) == [1, 3, 4]
    assert sample_tracks(fruits, 1, seed=0) == [3]  # longest first
    two = sample_tracks(fruits, 2, seed=5)
    assert two == sample_tracks(fruits, 2, seed=5) and 3 in two and 2 not in two


def test_table_page_holds_every_row_rounded():
    frame = pd.DataFrame(
        {
            "method": ["nn", "riccardi", "attention"],
            "CM": [12.0, 3.0, 0.0],
            "mF1": [66.66667, float("nan"), 40.0],
        }
    )
    page = table_html(frame, "Scores", "a note")
    assert page.count("<tr>") == 4  # header + 3 rows
    assert ">12<" in page and ">66.67<" in page and ">40.00<" in page and ">riccardi<" in page
    assert '<td class="num"></td>' in page and "a note" in page


def test_match_picture_ties_predicted_fruit_by_shared_points(tmp_path):
    """Point IoU: prediction 21 covers most of GT fruit 1, prediction 22 only a sliver of GT 2."""
    from fruitpipe.io.fruits import fruits_from_points
    from fruitpipe.io.instances import write_instances
    from fruitpipe.io.points import PointTable, write_points

    rng = np.random.default_rng(1)
    xyz = np.concatenate(
        [
            rng.normal((0.1, 0.0, 0.3), 0.005, (40, 3)),
            rng.normal((0.3, 0.0, 0.3), 0.005, (40, 3)),
            rng.uniform((0.0, -0.1, 0.0), (0.4, 0.1, 0.1), (100, 3)),
        ]
    )
    rgb = np.full((180, 3), 120, np.uint8)
    gt = np.concatenate([np.full(40, 1), np.full(40, 2), np.zeros(100)]).astype(np.uint32)
    pred = np.concatenate([np.full(36, 21), np.zeros(4), np.full(3, 22), np.zeros(137)]).astype(np.uint32)
    write_points(tmp_path / "points.parquet", PointTable(xyz, rgb, instance=gt))
    write_instances(tmp_path / "instances.parquet", pred, np.ones(180, np.float32))
    write_fruits(tmp_path / "gt.parquet", fruits_from_points(xyz, rgb, gt), {})
    write_fruits(tmp_path / "predicted.parquet", fruits_from_points(xyz, rgb, pred), {})
    write_fruits(tmp_path / "previous.parquet", fruits_from_points(xyz, rgb, gt), {})
    write_matches(tmp_path / "matches.parquet", matches_frame(np.array([21, 22]), np.array([1, 2], float)))
    out = tmp_path / "matches.png"
    assert (
        plot(
            "matches",
            "--previous-fruits",
            tmp_path / "previous.parquet",
            "--current-fruits",
            tmp_path / "predicted.parquet",
            "--picture",
            "nn",
            tmp_path / "matches.parquet",
            out,
            "--instances",
            "minkpanoptic",
            "--session",
            "b",
            "--previous-session",
            "a",
            "--gt-fruits",
            tmp_path / "gt.parquet",
            "--points",
            tmp_path / "points.parquet",
            "--predicted-instances",
            tmp_path / "instances.parquet",
            "--settings",
            '{"reid_eval": {"iou_mode": "points"}, "report": {"match_level": 0.5, "section_length": 0}}',
        )
        == 0
    )
    assert_png(out)
    from fruitpipe.metrics.association import point_iou_pairs, tie_predictions

    truth = tie_predictions(
        point_iou_pairs(gt, pred, np.array([1, 2]), np.array([21, 22])), 2, 0.5, np.array([1, 2])
    )
    assert list(truth) == [1, 0]  # IoU 36/40 ties 21 to 1; 3/40 is below the level, so 22 is a new fruit
    decided = decisions(
        np.array([1, 2]),
        fruits_from_points(xyz, rgb, pred),
        truth,
        matches_frame(np.array([21, 22]), np.array([1, 2], float)),
    )
    assert list(decided["outcome"]) == ["CM", "FM"]
