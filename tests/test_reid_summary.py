"""The table of results/reid_metrics.csv: pooled ``all``-session rows, ``avg``-level rows, order."""

import pandas as pd
import pytest

from fruitpipe.metrics.reid import COUNT_COLUMNS, ROW_COLUMNS, reid_scores, reported_scores, summary_table


def row(instances: str, level: str, session: str, counts: list[int]) -> dict[str, object]:
    scored = dict(zip(COUNT_COLUMNS, counts))
    scores = {k: 100.0 * v for k, v in reid_scores(scored).items()}
    mode = "none" if level == "GT" else "points"
    keys = {"method": "nn", "instances": instances, "level": level, "session": session}
    return {**keys, "protocol": "reference", "iou_mode": mode, **scored, **scores}


ROWS = pd.DataFrame(
    [
        row("seg", "0.20", "w3", [2, 0, 1, 1, 0]),
        row("seg", "0.10", "w3", [3, 1, 0, 1, 1]),
        row("seg", "0.10", "w2", [1, 0, 0, 2, 1]),
        row("seg", "0.20", "w2", [1, 1, 0, 2, 0]),
        row("ground_truth", "GT", "w3", [4, 0, 0, 1, 0]),
    ],
    columns=ROW_COLUMNS,
)


def test_pooled_rows_score_the_summed_counts():
    table = summary_table(ROWS)
    pooled = table[(table["session"] == "all") & (table["level"] == "0.10")].iloc[0]
    assert [pooled[c] for c in COUNT_COLUMNS] == [4, 1, 0, 3, 2]
    assert pooled["mF1"] == pytest.approx(100 * reid_scores(dict(zip(COUNT_COLUMNS, [4, 1, 0, 3, 2])))["mF1"])


def test_average_rows_average_over_the_iou_levels_only():
    table = summary_table(ROWS)
    averaged = table[table["level"] == "avg"]
    assert set(averaged["instances"]) == {"seg"}  # ground truth has only level GT
    w3 = averaged[averaged["session"] == "w3"].iloc[0]
    assert w3["CM"] == 2.5 and w3["mF1"] == pytest.approx(ROWS.loc[[0, 1], "mF1"].mean())


def test_order_is_method_instances_protocol_then_level_then_session():
    table = summary_table(ROWS)
    seg = table[table["instances"] == "seg"]
    assert list(zip(seg["level"], seg["session"])) == [
        ("0.10", "w3"), ("0.10", "w2"), ("0.10", "all"),
        ("0.20", "w3"), ("0.20", "w2"), ("0.20", "all"),
        ("avg", "w3"), ("avg", "w2"), ("avg", "all"),
    ]  # fmt: skip
    assert list(table["instances"].unique()) == ["ground_truth", "seg"]
    assert list(table.columns) == ROW_COLUMNS


def test_a_pair_without_negatives_is_undefined_but_the_pooled_row_is_not(tmp_path):
    counts = dict(zip(COUNT_COLUMNS, [3, 0, 0, 0, 0]))
    undefined = {**row("ground_truth", "GT", "w2", list(counts.values())), **reported_scores(counts)}
    table = summary_table(
        pd.concat([ROWS, pd.DataFrame([undefined], columns=ROW_COLUMNS)], ignore_index=True)
    )
    gt = table[table["instances"] == "ground_truth"].set_index("session")
    assert gt.loc["w2", "F1p"] == 100.0 and pd.isna(gt.loc["w2", "F1n"]) and pd.isna(gt.loc["w2", "mF1"])
    # pooled over w2 and w3: CM 7, TN 1, nothing else -> F1p 100, F1n 100
    assert gt.loc["all", "F1n"] == pytest.approx(100.0) and gt.loc["all", "mF1"] == pytest.approx(100.0)
    path = tmp_path / "reid_metrics.csv"
    table.to_csv(path, index=False, float_format="%.6g")
    line = next(li for li in path.read_text().splitlines() if li.startswith("nn,ground_truth,GT,w2,"))
    assert line.endswith(",100,,")  # undefined F1n and mF1 are empty cells
    back = pd.read_csv(path, dtype={"level": str})
    assert back[(back["instances"] == "ground_truth") & (back["session"] == "w2")]["mF1"].isna().all()
