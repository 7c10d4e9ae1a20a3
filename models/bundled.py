"""The checkpoint shipped with the package (trained on generated scenes; provenance beside it)."""

from __future__ import annotations

from pathlib import Path

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"


def bundled_checkpoint() -> Path:
    return WEIGHTS_DIR / "ucsnet_synth.ckpt"
