"""Training UCS-Net as published, on generated scenes or DTU (needs the ``export`` extra: torch)."""
