"""``snakemake --report``: the tiny season's report is one self-contained HTML file whose
figures a real browser (headless Chromium) decodes and shows.

The season runs with the cheap matchers on ground-truth fruit (no model training), which
yields every kind of report entry but the segmentation figure (tested in test_plots.py).
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import run_snakemake, write_config

FIGURES = [
    "results/report/reid_radar.png",
    "results/report/reid_levels.png",
    "results/report/growth_tracks.png",
    "results/report/fruit_counts.png",
    # One job draws every matcher's picture of a pair: asking for one brings the other.
    "results/report/matches/nn/ground_truth/week3.png",
    "results/report/matches/riccardi/ground_truth/week3.png",
    "results/report/matches/riccardi/ground_truth/week4.png",
    "results/report/matches/nn/ground_truth/week4.png",
]
TABLES = [
    "results/report/tables/reid_metrics.html",
    "results/report/tables/weekly.html",
    "results/report/tables/tracking.html",
]
SECTIONS = {
    "reid_eval": {"methods": ["nn", "riccardi"], "instances": ["ground_truth"]},
    "growth": {"method": "nn", "instances": "ground_truth"},
    "report": {"section_length": 0},
}

# Shows every image entry through the report's own viewer (the app's setView, as a click
# on the entry does), waits for the browser to decode it, and writes what it measured into
# the page, where --dump-dom prints it.
CHECK_SCRIPT = """
<script>
window.addEventListener("load", function () {
  const paths = Object.keys(results).filter(p => results[p].mime_type.startsWith("image/"));
  const measured = {};
  let index = 0, waited = 0;
  function finish() {
    const out = document.createElement("pre");
    out.id = "fruitpipe-check";
    out.textContent = JSON.stringify({images: measured, menu: document.querySelector("#app").innerText});
    document.body.appendChild(out);
  }
  function show() {
    if (index >= paths.length) { finish(); return; }
    app.setView({content: "img", contentPath: results[paths[index]].data_uri, resultPath: paths[index]});
    waited = 0;
    setTimeout(poll, 50);
  }
  function poll() {
    const uri = results[paths[index]].data_uri;
    const img = Array.from(document.querySelectorAll("#app img")).find(i => i.getAttribute("src") === uri);
    if ((img && img.complete) || waited > 200) {
      measured[paths[index]] = img ? [img.naturalWidth, img.naturalHeight] : null;
      index += 1;
      show();
    } else {
      waited += 1;
      setTimeout(poll, 50);
    }
  }
  setTimeout(show, 200);
});
</script>
"""


def chromium() -> str | None:
    return next((shutil.which(name) for name in ("chromium", "chromium-browser") if shutil.which(name)), None)


@pytest.fixture(scope="module")
def report(tiny_season: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    workdir = tmp_path_factory.mktemp("report_run")
    write_config(workdir, tiny_season / "sessions.tsv", **SECTIONS)
    run_snakemake(workdir, *FIGURES, *TABLES)
    run_snakemake(workdir, "--report", "results/report.html", *FIGURES, *TABLES)
    return workdir / "results" / "report.html"


def embedded_results(page: str) -> dict[str, dict]:
    match = re.search(r"var results = (\{.*?\});\s*</script>", page, re.S)
    assert match, "the report holds no results block"
    return json.loads(match.group(1))


def test_report_is_one_file_with_every_figure_and_table_embedded(report):
    page = report.read_text(encoding="utf-8")
    results = embedded_results(page)
    assert sorted(results) == sorted(FIGURES + TABLES)
    for path in FIGURES:
        entry = results[path]
        assert entry["mime_type"] == "image/png" and entry["caption"], path
        png = base64.b64decode(entry["data_uri"].split(",", 1)[1])
        assert png == (report.parents[1] / path).read_bytes()
    for path in TABLES:
        entry = results[path]
        assert entry["mime_type"] == "text/html"
        table = base64.b64decode(entry["data_uri"].split(",", 1)[1]).decode("utf-8")
        assert "<table>" in table and table.count("<tr>") >= 2, path
    # Self-contained: nothing is fetched from elsewhere.
    assert not re.search(r"""(src|href)=["']https?://""", page)


def test_report_renders_its_images_in_headless_chromium(report, tmp_path):
    browser = chromium()
    if browser is None:
        pytest.skip("chromium is not installed (Debian package `chromium`)")
    page = report.read_text(encoding="utf-8")
    checked = tmp_path / "report_check.html"
    head, body_end, tail = page.rpartition("</body>")  # the last one: scripts inside quote the tag too
    checked.write_text(head + CHECK_SCRIPT + body_end + tail, encoding="utf-8")
    proc = subprocess.run(
        [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--virtual-time-budget=60000",
            "--dump-dom",
            checked.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )
    match = re.search(r'<pre id="fruitpipe-check">(.*?)</pre>', proc.stdout, re.S)
    assert match, f"the page did not finish its check:\n{proc.stderr[-3000:]}"
    measured = json.loads(
        match.group(1).replace("&quot;", '"').replace("&amp;", "&").replace("&lt;", "<").replace("&gt;", ">")
    )
    assert sorted(measured["images"]) == sorted(FIGURES)
    for path, size in measured["images"].items():
        assert size is not None and size[0] > 200 and size[1] > 100, (path, size)
    for category in ("Re-identification", "Growth", "Matches between sessions", "Tables"):
        assert category in measured["menu"] or category.upper() in measured["menu"].upper()
