"""``fruitpipe growth ACTION``: season-long fruit tracks and what is read from them.

``tables`` chains per-pair matches into tracks and writes the CSV growth tables;
``tracking`` scores each matcher's tracks against ground truth; ``inspect`` writes a LAZ
of one session with semantic, instance and track id as extra dimensions.
"""

NAME = "growth"
HELP = "season-long tracks: growth tables, tracking scores, inspection clouds"
