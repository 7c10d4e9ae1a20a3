"""``ucs-bench``: PyTorch and the runtime's backends side by side (needs the ``export`` extra)."""
