"""``fruitpipe reid ACTION``: re-identification of fruit between consecutive sessions.

``baseline`` links a session pair with a baseline (``nn``, whose threshold ``tune-nn``
tunes, or ``riccardi``); ``train`` trains the learned matcher, ``describe`` computes its
per-fruit descriptors and ``match`` links a pair with it; ``evaluate`` scores one pair's
matches at one level and ``aggregate`` gathers the scores into ``results/reid_metrics.csv``.
"""

NAME = "reid"
HELP = "fruit re-identification: baselines, learned matcher, evaluation"
