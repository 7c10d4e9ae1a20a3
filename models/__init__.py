"""UCS-Net in PyTorch and checkpoint loading (needs the ``export`` extra: torch)."""

from .checkpoint import extract_state_dict, load_model, match_state_dict, read_checkpoint, save_checkpoint
from .network import UCSNet

__all__ = ["UCSNet", "load_model", "read_checkpoint", "extract_state_dict", "match_state_dict",
           "save_checkpoint"]
