"""Checkpoints that travel with the repository, and the JSON that says where they came from.

``publish(ckpt, dest, provenance)`` copies a training checkpoint atomically, either whole (a
resume file: model, optimizer, step, history, settings; about 11 MiB for UCS-Net with Adam's
moments) or as bundled weights (the official ``{"epoch", "model", "optimizer": None}``, about
3.7 MiB), and writes ``<dest stem>.json`` beside ``provenance`` with the training history, the
steps and the file's sha256.

``python -m ucsnet_deploy.training.provenance CKPT DEST [--weights-only] [--json PATH]
[--command CMD ...] [--note TEXT] [--validation FILE.json]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from ucsnet_deploy.common.errors import UcsError, cli_entry
from ucsnet_deploy.common.fsutil import atomic_path, check_apart, sha256_file, write_text_atomic
from ucsnet_deploy.models.checkpoint import INFERENCE_KEY, read_checkpoint, recorded_settings


def _save(obj, dest: Path) -> None:
    with atomic_path(dest) as tmp:
        torch.save(obj, tmp)
    dest.chmod(0o644)  # a file of the repository, not a private temporary


def _write_json(info: dict, json_path: Path) -> None:
    write_text_atomic(json_path, json.dumps(info, indent=1, default=str) + "\n")
    json_path.chmod(0o644)


def publish(ckpt, dest, provenance: dict, weights_only: bool = False, json_path=None,
            inference: dict | None = None, validation=None) -> dict:
    """Copy ``ckpt`` to ``dest`` (whole, or only the weights) and write its provenance JSON;
    ``inference``: the settings the weights are to be run with, recorded in the file
    (:data:`~ucsnet_deploy.models.checkpoint.INFERENCE_KEY`) and the JSON. ``validation``: the
    file ``provenance["validation"]`` was read from, which neither output may replace."""
    json_path = Path(json_path) if json_path else Path(dest).with_suffix(".json")
    check_apart(dest, {"CKPT": ckpt}, "DEST")  # a copy over its own source would lose what it drops
    check_apart(json_path, {"CKPT": ckpt, "DEST": dest, **({"--validation": validation} if validation else {})},
                "--json")
    if validation:
        check_apart(dest, {"--validation": validation}, "DEST")
    obj = read_checkpoint(ckpt)
    if not isinstance(obj, dict) or "model" not in obj:
        raise UcsError(f"{ckpt}: expected a checkpoint written by ucs-train (a dict with 'model')")
    out = {"epoch": obj.get("epoch", 0), "model": obj["model"], "optimizer": None} if weights_only else dict(obj)
    if recorded_settings(obj, ckpt):  # the settings the weights are run with travel with them (checked)
        out[INFERENCE_KEY] = obj[INFERENCE_KEY]
        inference = inference or dict(obj[INFERENCE_KEY])
    if inference:
        recorded_settings({INFERENCE_KEY: inference}, "inference")  # checked before anything is written
        out[INFERENCE_KEY] = dict(inference)
    dest = Path(dest)
    _save(out, dest)
    history = obj.get("history", [])
    info = {**provenance, "file": dest.name, "source": str(ckpt), "step": int(obj.get("step", 0)),
            "settings": obj.get("settings"), "phases": obj.get("phases"), "history": history,
            "training_seconds_last_phase": history[-1]["seconds"] if history else None,
            "bytes": dest.stat().st_size, "sha256": sha256_file(dest)}
    if obj.get("averaged_from"):  # ucs-train --average: the checkpoints it is the mean of
        info["averaged_from"] = obj["averaged_from"]
    if inference:
        info[INFERENCE_KEY] = dict(inference)
    _write_json(info, json_path)
    return info


def record_inference(dest, inference: dict, note: str, json_path=None) -> dict:
    """Record ``inference`` settings in the published weights ``dest`` (weights unchanged) and in
    its provenance JSON (``bytes``, ``sha256``, ``inference``, ``note`` appended to ``notes``)."""
    dest = Path(dest)
    json_path = Path(json_path) if json_path else dest.with_suffix(".json")
    check_apart(json_path, {"DEST": dest}, "--json")
    obj = read_checkpoint(dest)
    recorded_settings({INFERENCE_KEY: inference}, "inference")
    info = json.loads(json_path.read_text())
    _save({**obj, INFERENCE_KEY: dict(inference)}, dest)
    info.update({"bytes": dest.stat().st_size, "sha256": sha256_file(dest), INFERENCE_KEY: dict(inference),
                 "notes": [*info.get("notes", []), note]})
    _write_json(info, json_path)
    return info


@cli_entry
def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m ucsnet_deploy.training.provenance", description=__doc__)
    p.add_argument("ckpt")
    p.add_argument("dest")
    p.add_argument("--weights-only", action="store_true")
    p.add_argument("--json", default=None, help="provenance file (default: DEST with .json)")
    p.add_argument("--command", action="append", default=[], help="a command of the run (repeatable)")
    p.add_argument("--note", action="append", default=[], help="free text (repeatable)")
    p.add_argument("--validation", default=None, help="a validation.json of ucs-train --validate to include")
    p.add_argument("--interval-scale", type=float, default=None,
                   help="the interval scale (lambda) to run the weights with, recorded in the file")
    args = p.parse_args(argv)
    prov = {"commands": args.command, "notes": args.note}
    if args.validation:
        try:
            prov["validation"] = json.loads(Path(args.validation).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise UcsError(f"--validation {args.validation}: cannot be read as JSON ({exc})") from None
    info = publish(args.ckpt, args.dest, prov, args.weights_only, args.json,
                   {"interval_scale": args.interval_scale} if args.interval_scale is not None else None,
                   validation=args.validation)
    print(f"wrote {args.dest} ({info['bytes'] / 2**20:.1f} MiB, step {info['step']}) and its provenance")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
