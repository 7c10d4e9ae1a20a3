"""Seed ranges of generated scenes, kept apart so that no evaluation scene was trained on.

Training draws from ``[TRAIN_SEED_BASE, ...)`` (``+ 100_000 * run seed``), validation from
``[VAL_SEED_BASE, ...)``; the demo's and the bench's held-out scene uses a seed outside both.
"""

TRAIN_SEED_BASE = 1_000
VAL_SEED_BASE = 900_000
HELD_OUT_SEED = 7_000_000
#: :class:`~ucsnet_deploy.training.data.WorldSource` draws its scenes from this range, above every
#: fixed seed (the demo's held-out scene, the tests', validation's).
WORLD_SEEDS = (100_000_000, 2**31)
