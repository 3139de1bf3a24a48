"""``fruitpipe segment ACTION``: fruit instances, one module per action.

``fruits`` writes the ground-truth fruit table of a labelled session; ``train`` fits the
sparse U-Net on train sessions and picks checkpoint and bandwidth on val sessions;
``infer`` segments a whole row; ``baseline-tune``/``baseline`` do the same for the
classical segmenter; ``bandwidth`` chooses a trained network's mean-shift bandwidth anew;
``evaluate`` scores a session's predictions (panoptic quality on the stitched row) and
``report`` gathers the per-session scores into one table. Knobs come as ``--settings``
(config layout, section ``segment``; see fruitpipe.settings).
"""

NAME = "segment"
HELP = "fruit instance segmentation: ground-truth fruit, train, infer, classical baseline, evaluate"
