"""Names the predictor's commands offer as choices, kept free of heavy imports (``af X --help`` reads them)."""

EFFECT_TARGETS = ("perception", "simulator")
"""Where a depth window's effect target comes from: the perceived object positions (first and last, thesis
6.2.3) or the simulator's final and initial poses. Simulator-source windows always have the simulator's."""

FRAME_KINDS = ("af", "ef", "ef-rot", "hand-af", "pca", "view-adaptive")
"""The frame kinds ``af train --frame`` and ``af experiment --frames`` take (``af_predictor.kinds``: what each
is)."""

HELD_OUT_EVERY = 100
"""Epochs between two evaluations on the held-out windows (``af train --test-every``'s default; thesis figure
13's test RMSE over the epochs)."""
