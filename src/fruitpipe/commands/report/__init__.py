"""``fruitpipe report FIGURE``: the report's pictures (PNG) and tables (HTML) from the pipeline's outputs.

Figures: ``reid-radar``, ``reid-levels`` (from results/reid_metrics.csv), ``segmentation``
(results/segmentation_metrics.csv), ``growth`` and ``weekly`` (results/growth/*.csv),
``matches`` (a top-down picture of one session pair's decisions) and ``table`` (any
metrics CSV as an HTML page), one module each. Each writes one file atomically; an empty
input gives a figure saying so. A figure's knobs come as ``--settings`` (config layout,
see each module's KNOBS and fruitpipe.plots.knobs).
"""

NAME = "report"
HELP = "draw the report's figures (PNG) and metrics tables (HTML)"
