"""Training UCS-Net as published (spec sheet, "Training as published"), on generated scenes or DTU.

- Loss: smooth L1 between each stage's depth and the ground truth at that stage's resolution
  (nearest-downsampled), over pixels whose ground truth lies in [d_min, d_max]; stage weights
  0.5, 1, 2. The ATV between stages is detached (the model does that).
- Adam (0.9, 0.999); learning rate 0.0016 for batch 16, scaled linearly with the batch; a
  500-step warm-up from a third of it; halved at 10/16, 12/16 and 14/16 of the run (the published
  schedule halves after epochs 10, 12 and 14 of 16).
- Option (``loss_in_intervals``, not published): the depths of each sample are divided by its
  ``DEPTH_INTERVAL`` before the loss, so that scenes whose scales differ a hundredfold weigh
  alike (DTU's interval is 2.5 mm, so on DTU this is the published loss over 2.5).
- Optional bf16 autocast over the convolution networks only: the warp, the variance and the
  regression stay fp32.
"""

from __future__ import annotations

import contextlib
import json
import math
import shutil
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import CheckpointError, UcsError
from ucsnet_deploy.common.fsutil import atomic_path, shown_names
from ucsnet_deploy.models import UCSNet, save_checkpoint
from ucsnet_deploy.models.checkpoint import (ABSURD_WEIGHT, INFERENCE_KEY, check_weights, extract_state_dict,
                                             match_state_dict, read_checkpoint, recorded_settings, tensor_kind_problem)

STAGE_WEIGHTS = (0.5, 1.0, 2.0)


@dataclass
class TrainSettings:
    steps: int = 6000
    batch: int = 2
    lr_batch16: float = 0.0016
    warmup: int = 500
    steps_per_epoch: int = 250
    bf16: bool = True
    seed: int = 0
    threads: int | None = None
    fp32_stages: tuple = ()  # stages (0-2) whose 3D U-Net stays fp32 under bf16 autocast
    loss_in_intervals: bool = False
    keep_checkpoints: bool = False  # also keep OUT/step{N}.ckpt at every epoch
    device: str = "cpu"  # torch device the network trains on ("cuda": the first GPU)

    @property
    def lr(self) -> float:
        return self.lr_batch16 * self.batch / 16


def learning_rate(step: int, s: TrainSettings) -> float:
    lr = s.lr
    if step < s.warmup:
        lr *= 1 / 3 + (2 / 3) * step / s.warmup
    for frac in (10 / 16, 12 / 16, 14 / 16):
        if step >= frac * s.steps:
            lr *= 0.5
    return lr


def stage_loss(outputs, depth_gt, depth_min, depth_max, unit=None):
    """Weighted smooth L1 over the three stages; ``depth_gt`` (B, H, W) at full resolution;
    ``unit`` (B,), where given, the length each sample's depths are measured in."""
    scale = torch.ones_like(depth_min) if unit is None else 1.0 / unit
    total = 0.0
    per_stage = []
    for w, out in zip(STAGE_WEIGHTS, outputs):
        d = out["depth"] * scale.view(-1, 1, 1)
        gt = F.interpolate(depth_gt.unsqueeze(1), size=d.shape[-2:], mode="nearest").squeeze(1)
        mask = (gt >= depth_min.view(-1, 1, 1)) & (gt <= depth_max.view(-1, 1, 1))
        gt = gt * scale.view(-1, 1, 1)
        loss = F.smooth_l1_loss(d[mask], gt[mask]) if mask.any() else d.sum() * 0
        per_stage.append(float(loss.detach()))
        total = total + w * loss
    return total, per_stage


def _batch_tensors(samples, device="cpu"):
    imgs = torch.from_numpy(np.stack([s["images"] for s in samples]))
    K = torch.from_numpy(np.stack([s["intrinsics"] for s in samples]))
    E = torch.from_numpy(np.stack([s["extrinsics"] for s in samples]))
    gt = torch.from_numpy(np.stack([s["depth_gt"] for s in samples]))
    dmin = torch.tensor([s["depth_min"] for s in samples], dtype=torch.float32)
    dmax = torch.tensor([s["depth_max"] for s in samples], dtype=torch.float32)
    return tuple(t.to(device, non_blocking=True) for t in (imgs, K, E, gt, dmin, dmax))


def check_device(device: str) -> None:
    """Refuse, before any work, a ``--device`` this torch cannot train on."""
    if device == "cpu":
        return
    if device == "cuda":
        if not torch.cuda.is_available():
            raise UcsError(f"--device cuda: this torch ({torch.__version__}) sees no CUDA GPU; train with "
                           "--device cpu, or install a CUDA build of torch on a machine with a GPU")
        return
    raise UcsError(f"--device: expected cpu or cuda, got {device!r}")


@torch.no_grad()
def validate(model, samples) -> dict:
    """Median relative depth error per stage and the stage-3 fraction within 2 %."""
    was = model.training
    model.eval()
    device = next(model.parameters()).device
    rel = [[], [], []]
    for s in samples:
        imgs, K, E, gt, dmin, dmax = _batch_tensors([s], device)
        outs = model(imgs, K, E, dmin, dmax)
        for i, o in enumerate(outs):
            g = F.interpolate(gt.unsqueeze(1), size=o["depth"].shape[-2:], mode="nearest").squeeze(1)
            m = (g >= dmin.view(-1, 1, 1)) & (g <= dmax.view(-1, 1, 1))
            rel[i].append(((o["depth"][m] - g[m]).abs() / g[m]).float().cpu().numpy())
    model.train(was)
    r = [np.concatenate(x) for x in rel]
    return {"median_rel": [float(np.median(x)) for x in r], "within_2pct_stage3": float((r[2] < 0.02).mean())}


#: Consecutive unusable updates after which training stops instead of skipping another.
MAX_SKIPPED_IN_A_ROW = 5


def _usable_update(loss, model) -> bool:
    """Whether the loss is finite and every gradient finite and at most :data:`MAX_GRADIENT` in
    magnitude (one host synchronisation per step, not one a tensor). A finite gradient beyond that
    (a kernel's garbage: above 1.8e19 its square overflows float32) would leave Adam's moments
    infinite, or beyond what a checkpoint may hold, and the run's checkpoints unresumable."""
    checks = [torch.isfinite(loss).all()] + [p.grad.abs().amax() <= MAX_GRADIENT for p in model.parameters()
                                             if p.grad is not None and p.grad.numel()]  # NaN fails too
    return bool(torch.stack(checks).all())


#: The files ucs-train's modes write into OUT, besides ``step{N}.ckpt`` and hidden lock files and
#: temporaries: training's last checkpoint, --average's mean, --validate's figures.
TRAINING_OUT_FILES = ("last.ckpt", "average.ckpt", "validation.json")


def check_folder_of_ucs_train(out_dir, mode: str = "train") -> bool:
    """Refuse an ``OUT`` that is not a folder or holds what ucs-train does not write (hidden
    names aside: its lock files and temporaries): anything else is someone's, and ``mode``
    ("train", "average", "validate") would add its files among them. Whether OUT exists."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UcsError(f"{out_dir}: exists and is not a directory; OUT is the folder ucs-train writes to")
    if not out_dir.is_dir():
        return False
    foreign = sorted(p.name for p in out_dir.iterdir()
                     if not (p.name.startswith(".") or p.name in TRAINING_OUT_FILES
                             or (p.name.startswith("step") and p.name.endswith(".ckpt"))))
    if foreign:
        shown = shown_names(foreign, 3)
        raise UcsError(f"{out_dir}: holds {len(foreign)} entr{'y' if len(foreign) == 1 else 'ies'} ucs-train does "
                       f"not write ({shown}); {mode} into an empty folder, or a folder of ucs-train's")
    return True


def check_training_out(out_dir, resume=None) -> None:
    """Refuse an ``OUT`` that holds another run's checkpoints: training would write its own
    ``last.ckpt`` over them and mix its ``step{N}.ckpt`` among theirs. Continuing the run in it
    (``resume`` a checkpoint inside ``OUT``) is what may write there."""
    out_dir = Path(out_dir)
    if resume is not None and not Path(resume).is_file():
        import os

        from ucsnet_deploy.models.checkpoint import non_file_kind

        if Path(resume).exists() and not Path(resume).is_dir():  # a FIFO, a device: never opened
            raise UcsError(f"--resume {resume}: is {non_file_kind(os.stat(resume).st_mode)}, not a regular file; "
                           "expected a checkpoint file")
        raise UcsError(f"--resume {resume}: no such checkpoint file" + (" (a directory)" if Path(resume).is_dir() else ""))
    if not check_folder_of_ucs_train(out_dir, "train"):
        return
    held = sorted(p.name for p in out_dir.glob("*.ckpt") if p.name == "last.ckpt" or p.name.startswith("step"))
    if held and not (resume is not None and Path(resume).resolve().parent == out_dir.resolve()):
        shown = shown_names(held, 3)
        raise UcsError(f"{out_dir}: holds the checkpoints of a run ({shown}); continue it with --resume "
                       f"{out_dir / 'last.ckpt'}, or train into an empty folder")


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else f"a {type(value).__name__}"


#: Bounds on Adam's moments that no real state of ucs-train's comes near, so that a resumed state
#: cannot move the weights by more than a normal step. ``exp_avg`` is a moving average of the
#: gradients and ``exp_avg_sq`` one of their squares: in ucs-train's runs (the resume checkpoints
#: in checkpoints/, 4200 to 6000 steps, first epochs included) |exp_avg| stays below 5 and
#: exp_avg_sq below 90. 1e6 and 1e12 (gradients of a million) leave a margin of 10^5 or more, and
#: are far below float32's range (3e38), where the squares of the next gradients would overflow.
MAX_EXP_AVG = 1e6
MAX_EXP_AVG_SQ = 1e12
#: The largest gradient an update may use: Adam's moments are moving averages of the gradients and
#: their squares, so with every gradient within it they stay within MAX_EXP_AVG and MAX_EXP_AVG_SQ,
#: and every checkpoint training writes can be resumed from.
MAX_GRADIENT = min(MAX_EXP_AVG, math.sqrt(MAX_EXP_AVG_SQ))
#: For any gradients, Adam's moments obey |exp_avg| <= k * sqrt(exp_avg_sq), with
#: k = (1 - b1) / sqrt((1 - b2) (1 - b1^2 / b2)) (Cauchy-Schwarz over the two moving averages;
#: 7.3 for ucs-train's betas (0.9, 0.999); its runs reach 2.5): an exp_avg beyond that, which
#: only an edited file has, makes the update lr * exp_avg / sqrt(exp_avg_sq) as large as it
#: likes. Allowed: twice k, plus 1e-20 for gradients whose squares underflow to 0 in float32.
MOMENT_RATIO_MARGIN = 2.0
MOMENT_RATIO_SLACK = 1e-20
#: Keys of an Adam param_group that are hyperparameters a checkpoint may carry (the learning rate
#: is set anew every step); every other key (amsgrad, maximize, capturable, differentiable,
#: foreach, fused, decoupled_weight_decay ...) must be what ucs-train's own Adam has.
_ADAM_NUMBERS = ("params", "lr", "initial_lr", "betas", "eps", "weight_decay")


def _moment_ratio_bound(betas):
    """The largest |exp_avg| / sqrt(exp_avg_sq) Adam with ``betas`` can reach (None: no bound)."""
    b1, b2 = (float(b) for b in betas)
    if b2 <= 0 or b1 * b1 >= b2:
        return None
    return (1 - b1) / math.sqrt((1 - b2) * (1 - b1 * b1 / b2))


def _load_optimizer(opt, state, path, names=None) -> None:
    """Load the checkpoint's ``optimizer`` into ``opt`` (Adam over UCS-Net's parameters), refusing,
    naming the key, a state that does not fit: one the first update would fail on (or write NaN
    or absurd values into the weights from), flags other than ucs-train's Adam's (amsgrad,
    maximize ...), and moments no Adam has (tensors of another kind, a negative exp_avg_sq,
    magnitudes beyond :data:`MAX_EXP_AVG`, :data:`MAX_EXP_AVG_SQ` or the moments' own bound).
    ``names``: the parameters' names, in order, for the messages."""
    def refuse(why):
        raise CheckpointError(f"{path}: key 'optimizer' {why}; resume from a checkpoint ucs-train wrote "
                              "(its Adam state over UCS-Net's parameters)")

    def param(i):
        return f"parameter {i}" + (f" ({names[i]})" if names and isinstance(i, int) and 0 <= i < len(names) else "")

    if not isinstance(state, dict):
        refuse(f"is {_shown(state)}, not a state_dict")
    # Before loading: torch casts the moments to the parameters' dtype on loading (an integer, a
    # complex moment would pass as another), and fails inside on a sparse or a meta one.
    raw = state.get("state")
    for pid, st in (raw.items() if isinstance(raw, dict) else ()):
        for key, t in (st.items() if isinstance(st, dict) else ()):
            if not isinstance(t, torch.Tensor):
                continue
            why = tensor_kind_problem(t)
            if why is None and key != "step" and not t.is_floating_point():
                why = str(t.dtype).replace("torch.", "")
            if why is not None:
                refuse(f"has {key} of {param(pid)} as a tensor of another kind ({why}), expected a dense "
                       "CPU tensor of floats")
    ours = {k: v for k, v in opt.param_groups[0].items() if k not in _ADAM_NUMBERS}
    try:
        opt.load_state_dict(state)
    except (ValueError, KeyError, TypeError, IndexError, AttributeError, RuntimeError) as exc:
        refuse(f"does not fit this network ({type(exc).__name__}: {' '.join(str(exc).split())[:160]})")
    for n, g in enumerate(opt.param_groups):
        for key, own in ours.items():
            v = g.get(key, own)
            if not (type(v) is type(own) and v == own):
                refuse(f"has {key} {_shown(v)} in param_groups[{n}], expected {own!r} (what ucs-train's Adam "
                       "uses; another Adam variant would not continue the run, or fail on its first step)")
        betas = g.get("betas")
        if not (isinstance(betas, (tuple, list)) and len(betas) == 2
                and all(isinstance(b, (int, float)) and not isinstance(b, bool) and 0 <= b < 1 for b in betas)):
            refuse(f"has betas {_shown(betas)}, expected two numbers in [0, 1)")
        for key in ("eps", "weight_decay"):
            v = g.get(key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                refuse(f"has {key} {_shown(v)}, expected a finite number >= 0")
    for i, (p, g) in enumerate((q, g) for g in opt.param_groups for q in g["params"]):
        st = opt.state.get(p)
        if not st:
            continue
        step = st.get("step")
        if not (isinstance(step, torch.Tensor) and step.numel() == 1 and bool(torch.isfinite(step).all())
                and float(step) >= 0) and not (isinstance(step, (int, float)) and not isinstance(step, bool)
                                               and math.isfinite(step) and step >= 0):
            refuse(f"has step {_shown(step)} for {param(i)}, expected a count >= 0")
        for key in ("exp_avg", "exp_avg_sq"):
            t = st.get(key)
            if not isinstance(t, torch.Tensor) or tuple(t.shape) != tuple(p.shape):
                got = f"shape {tuple(t.shape)}" if isinstance(t, torch.Tensor) else _shown(t)
                refuse(f"has {key} of {param(i)} as {got}, expected shape {tuple(p.shape)}")
            if not bool(torch.isfinite(t).all()):
                refuse(f"has non-finite values in {key} of {param(i)}")
        m, v = st["exp_avg"], st["exp_avg_sq"]
        if m.numel() == 0:
            continue
        if float(v.min()) < 0:
            refuse(f"has exp_avg_sq of {param(i)} negative (down to {float(v.min()):.3g}); an average of "
                   "squares is never negative")
        for key, t, bound in (("exp_avg", m, MAX_EXP_AVG), ("exp_avg_sq", v, MAX_EXP_AVG_SQ)):
            if float(t.abs().max()) > bound:
                refuse(f"has {key} of {param(i)} up to {float(t.abs().max()):.3g} in magnitude, expected at most "
                       f"{bound:g} (no Adam state of a real run comes near)")
        k = _moment_ratio_bound(g["betas"])
        if k is not None:
            excess = m.double().abs() - (MOMENT_RATIO_MARGIN * k * v.double().sqrt() + MOMENT_RATIO_SLACK)
            if float(excess.max()) > 0:
                refuse(f"has exp_avg of {param(i)} too large for its exp_avg_sq (|exp_avg| must stay below "
                       f"{MOMENT_RATIO_MARGIN * k:.3g} sqrt(exp_avg_sq) for betas {tuple(g['betas'])}; Adam's "
                       "moments cannot be otherwise)")


def load_resume(resume, model, opt, steps: int) -> tuple[int, list, dict]:
    """Load the checkpoint ``resume`` into ``model`` and ``opt``; its ``(step, history, record)``,
    ``record`` the run's own keys (``settings``, ``phases``, ``partial_epoch``, ``data_state``) as
    found. Refused,
    naming the file and key: weights that are not finite or not UCS-Net's, a ``step`` that is not
    a count, a ``history`` that is not a list of epoch records, an optimizer state that does not
    fit, and a ``step`` at or past ``steps`` (nothing would be trained, nor written)."""
    obj = read_checkpoint(resume)
    state = extract_state_dict(obj, resume)
    check_weights(state, resume)
    match_state_dict(model, state, resume)
    recorded_settings(obj, resume)  # an inference record ucs-export would refuse, refused here too
    step, history, record = 0, [], {}
    if isinstance(obj, dict):
        record = {k: obj[k] for k in ("settings", "phases", "partial_epoch", DATA_STATE_KEY, INFERENCE_KEY) if k in obj}
        step = obj.get("step", 0)
        if isinstance(step, bool) or not isinstance(step, int) or step < 0:
            raise CheckpointError(f"{resume}: key 'step' is {_shown(step)}, expected a whole number >= 0 "
                                  "(the optimizer steps the run had done)")
        history = obj.get("history")
        history = [] if history is None else history
        if not isinstance(history, list) or not all(isinstance(h, dict) for h in history):
            raise CheckpointError(f"{resume}: key 'history' is {_shown(history)}, expected a list of epoch "
                                  "records (dicts)")
        optimizer = obj.get("optimizer")
        if isinstance(optimizer, dict) and optimizer.get("state") == {} and step > 0:
            raise CheckpointError(f"{resume}: key 'optimizer': its 'state' is empty at step {step} (Adam's moments of "
                                  "the steps done are missing, and would restart from zero); expected the optimizer "
                                  "state ucs-train saves, or 'optimizer': None to resume with fresh moments")
        if optimizer is not None:
            _load_optimizer(opt, optimizer, resume, [n for n, _ in model.named_parameters()])
    if step >= steps:
        raise UcsError(f"{resume} is at step {step}, --steps {steps} leaves nothing to train: give a larger --steps")
    return step, list(history), record


def _model_and_optimizer(settings: TrainSettings, config: UCSNetConfig | None = None, device="cpu"):
    """The network on ``device`` and its Adam (a state loaded into it lands on that device)."""
    model = UCSNet(config).to(device)
    return model, torch.optim.Adam(model.parameters(), lr=settings.lr, betas=(0.9, 0.999))


def check_resume(resume, settings: TrainSettings, config: UCSNetConfig | None = None) -> dict:
    """Refuse, before any scene is generated, a checkpoint :func:`train` could not continue
    (:func:`load_resume`); it is loaded into a network of its own. Its run keys (``settings``,
    ``phases``, ``partial_epoch``)."""
    return load_resume(resume, *_model_and_optimizer(settings, config), settings.steps)[2]


def _sound_precision(model, settings: TrainSettings, log) -> TrainSettings:
    """``settings`` with every stage whose 3D U-Net this torch does not train soundly under bf16
    (:func:`bf16_check.stage_defects`) added to ``fp32_stages``, each said in a note, and bf16
    off where the feature network is not sound; what the checkpoints record is then what ran."""
    if not settings.bf16:
        return settings
    from . import bf16_check

    why = bf16_check.feature_defect(model)
    if why is not None:
        log(f"note: torch {torch.__version__}'s bf16 backward of the feature network is wrong on this machine "
            f"({why}); the run trains in fp32, as with --no-bf16")
        return replace(settings, bf16=False)
    defects = bf16_check.stage_defects(model, [s for s in range(len(model.config.planes))
                                               if s not in settings.fp32_stages])
    for s, why in sorted(defects.items()):
        log(f"note: torch {torch.__version__}'s bf16 backward of stage {s + 1}'s 3D U-Net is wrong on this "
            f"machine ({why}); that network trains in fp32, as with --fp32-stages {s + 1}")
    if not defects:
        return settings
    return replace(settings, fp32_stages=tuple(sorted(set(settings.fp32_stages) | set(defects))))


#: The checkpoint key of what the source of samples needs to go on as it was (the world
#: generator's pool of scenes).
DATA_STATE_KEY = "data_state"


def sample_rng(seed: int, step: int, attempt: int = 0) -> np.random.Generator:
    """The generator a step's samples are drawn with: a function of the run's seed, the step and
    the attempt at it (a skipped update retries with other samples), so that a resumed run draws
    what the uninterrupted run drew (the world generator's pool of scenes is kept in the
    checkpoint, :data:`DATA_STATE_KEY`, and rendered again on a resume)."""
    return np.random.default_rng([seed, step, attempt])


#: The settings of a phase that a resume with other values notes (the rest: where to write, how
#: many threads).
NOTED_SETTINGS = ("batch", "lr_batch16", "warmup", "steps_per_epoch", "bf16", "seed", "fp32_stages",
                  "loss_in_intervals", "device")


def _phase_changes(record: dict, settings: TrainSettings, data: dict | None) -> list[str]:
    """What this phase changes against the checkpoint's last one (``record``: its run keys), as
    ``name before -> now``; against its ``settings`` where it records no phases (an older file),
    nothing where it records neither."""
    phases = record.get("phases")
    last = phases[-1] if isinstance(phases, list) and phases and isinstance(phases[-1], dict) else None
    if last is None:  # a checkpoint from before phases were kept: its settings are the last phase's
        last = {"settings": record.get("settings")}
    before = {**_as_dict(last.get("settings")), **_as_dict(last.get("data"))}
    now = {**asdict(settings), **(data or {})}
    keys = [k for k in NOTED_SETTINGS if k in before] + [k for k in (data or {}) if k in before]
    return [f"{k} {_listed(before[k])} -> {_listed(now[k])}" for k in keys if _listed(before[k]) != _listed(now[k])]


def _as_dict(value) -> dict:
    return value if isinstance(value, dict) else {}


def _listed(value):
    return list(value) if isinstance(value, (list, tuple)) else value


def train(source, out_dir, settings: TrainSettings, config: UCSNetConfig | None = None,
          resume=None, val_samples=(), log=print, data: dict | None = None) -> Path:
    """Train on ``source`` (an object with ``sample(rng, batch) -> list[dict]``); returns the last
    checkpoint. ``data``: what the samples are (generator, size, views, ...), recorded with the
    settings in the checkpoint's ``phases``, one entry per run that trained it."""
    out_dir = Path(out_dir)
    check_training_out(out_dir, resume)
    out_dir.mkdir(parents=True, exist_ok=True)
    if settings.threads:
        torch.set_num_threads(settings.threads)
    torch.manual_seed(settings.seed)
    check_device(settings.device)
    model, opt = _model_and_optimizer(settings, config, settings.device)
    step, history, record = 0, [], {}
    if resume:
        step, history, record = load_resume(resume, model, opt, settings.steps)
        log(f"resumed from {resume} at step {step}")
        if isinstance(record.get(INFERENCE_KEY), dict):
            shown = ", ".join(f"{k} {v}" for k, v in record[INFERENCE_KEY].items())
            log(f"note: {resume} records the settings its weights are run with ({shown}); the checkpoints of "
                "this run do not (they were chosen for the weights as they were): validate them (ucs-train "
                "--validate) and record settings with the provenance helper's --interval-scale")
    settings = _sound_precision(model, settings, log)
    changes = _phase_changes(record, settings, data)
    if changes:
        log(f"note: this phase changes {'; '.join(changes)} (the checkpoint's phases keep each one's)")
    phases = list(record.get("phases") or []) if isinstance(record.get("phases"), list) else []
    phases.append({"from_step": step, "settings": asdict(settings), "data": dict(data or {}),
                   **({"resumed_from": str(resume)} if resume else {})})
    partial = _partial_epoch(record.get("partial_epoch"), step)
    model.autocast_dtype = torch.bfloat16 if settings.bf16 else None
    model.fp32_stages = set(settings.fp32_stages)
    model.train()
    t0 = time.perf_counter()
    last = out_dir / "last.ckpt"
    from tqdm import tqdm

    bar = tqdm(total=settings.steps, initial=step, unit="step", disable=None)
    try:
        with _stop_requests() as stop:
            _train_steps(model, opt, source, settings, val_samples, out_dir, bar, step, history, t0, stop,
                         phases, partial)
    finally:
        bar.close()
        model.autocast_dtype = None
    return last


@contextlib.contextmanager
def _stop_requests():
    """While training: the first SIGINT or SIGTERM (Ctrl-C, a time limit) asks the run to stop
    after the step in hand, keeping it (:func:`_train_steps` saves, then raises
    KeyboardInterrupt); a second one interrupts at once. Yields the request (``["SIGINT"]``
    once asked). Outside the main thread signals cannot be caught: nothing is changed there."""
    import signal
    import threading

    asked: list = []
    if threading.current_thread() is not threading.main_thread():
        yield asked
        return

    def request(signum, frame):
        if asked:
            raise KeyboardInterrupt
        asked.append(signal.Signals(signum).name)

    before = {sig: signal.signal(sig, request) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield asked
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)


def _train_steps(model, opt, source, settings, val_samples, out_dir, bar, step, history, t0, stop=(),
                 phases=(), partial=None):
    """The training loop of :func:`train`. Where ``stop`` has been asked (:func:`_stop_requests`),
    the steps since the last epoch are saved (``last.ckpt``, and ``step{N}.ckpt`` with
    ``keep_checkpoints``), with the epoch's losses so far (``partial_epoch``, which a resume
    at that step takes up, so that the epoch's record covers all its steps), and
    KeyboardInterrupt is raised."""
    last = out_dir / "last.ckpt"
    losses = list(partial["losses"]) if partial else []
    skipped = partial["skipped_updates"] if partial else 0  # updates skipped this epoch
    in_a_row = partial["attempt"] if partial else 0  # and in a row: the attempt at this step
    saved = step
    phases = list(phases)

    def save():
        if phases:
            phases[-1]["to_step"] = step
        _save(model, opt, out_dir, settings, step, history, phases,
              {"step": step, "losses": losses, "skipped_updates": skipped, "attempt": in_a_row}
              if losses or skipped else None, source.state() if hasattr(source, "state") else None)

    while step < settings.steps:
        if stop:
            if step > saved:
                save()
                bar.write(f"stopped ({stop[0]}) at step {step}: wrote {last}")
            raise KeyboardInterrupt
        for g in opt.param_groups:
            g["lr"] = learning_rate(step, settings)
        rng = sample_rng(settings.seed, step, in_a_row)
        imgs, K, E, gt, dmin, dmax = _batch_tensors(source.sample(rng, settings.batch), settings.device)
        outs = model(imgs, K, E, dmin, dmax)
        unit = (dmax - dmin) / model.config.depth_interval_factor if settings.loss_in_intervals else None
        loss, per_stage = stage_loss(outs, gt, dmin, dmax, unit)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if not _usable_update(loss, model):
            # A non-finite loss or gradient (a bf16 overflow) would make Adam write NaN into the
            # weights and every later step fail, an absurd one its moments infinite: the update is
            # skipped and the step retried with the next sample; a run that keeps failing stops,
            # its last checkpoint untouched.
            opt.zero_grad(set_to_none=True)
            skipped += 1
            in_a_row += 1
            bar.write(f"step {step + 1}: non-finite loss or gradient (or one above {MAX_GRADIENT:g}), update skipped "
                      f"({in_a_row} in a row)")
            if in_a_row >= MAX_SKIPPED_IN_A_ROW:
                kept = f"{last} holds the last completed epoch" if last.exists() else "no checkpoint was written"
                raise UcsError(f"step {step + 1}: {in_a_row} updates in a row had a non-finite loss or gradient (or one "
                              f"above {MAX_GRADIENT:g}); "
                               f"training stopped, {kept} (try --fp32-stages 1,2,3 or --no-bf16)")
            continue
        in_a_row = 0
        opt.step()
        step += 1
        losses.append(float(loss.detach()))
        bar.update(1)
        if step % settings.steps_per_epoch == 0 or step == settings.steps:
            epoch = _last_epoch(history) + 1  # numbered on across phases, whatever their epoch lengths
            rec = {"epoch": epoch, "step": step, "loss": float(np.mean(losses)),
                   "lr": learning_rate(step - 1, settings), "seconds": time.perf_counter() - t0}
            if skipped:
                rec["skipped_updates"] = skipped
            losses, skipped = [], 0
            if val_samples:
                model.autocast_dtype = None
                rec["val"] = validate(model, val_samples)
                model.autocast_dtype = torch.bfloat16 if settings.bf16 else None
            history.append(rec)
            bar.write(json.dumps(rec))
            save()
            saved = step


def check_trained_weights(model, step: int, last: Path) -> None:
    """Refuse to go on (and to save) once a weight is non-finite or absurd (above
    :data:`ABSURD_WEIGHT`, which every loader refuses): training diverged. One host
    synchronisation for all the tensors."""
    floats = [(k, t) for k, t in model.state_dict().items() if t.is_floating_point() and t.numel()]
    peaks = torch.stack([t.detach().abs().amax().float() for _, t in floats]).cpu()  # NaN where any is NaN
    bad = [f"{k} ({'non-finite' if not math.isfinite(float(m)) else f'|w| up to {float(m):.3g}'})"
           for (k, _), m in zip(floats, peaks) if not (math.isfinite(float(m)) and float(m) <= ABSURD_WEIGHT)]
    if bad:
        kept = f"{last} holds the last completed epoch" if last.exists() else "no checkpoint was written"
        shown = ", ".join(bad[:3]) + (f" and {len(bad) - 3} more" if len(bad) > 3 else "")
        raise UcsError(f"step {step}: training diverged: {len(bad)} weight tensor(s) are non-finite or absurd (above "
                       f"{ABSURD_WEIGHT:g}): {shown}; not saved, {kept} (resume from it with a smaller learning "
                       "rate, or check the optimizer state it was resumed from)")


def _partial_epoch(partial, step: int) -> dict | None:
    """A checkpoint's ``partial_epoch`` where it is of its ``step`` and well formed (losses: finite
    numbers), else None: a record the run cannot take up is left out, the epoch then counts the
    steps from here."""
    if not isinstance(partial, dict) or partial.get("step") != step:
        return None
    losses = partial.get("losses")
    if not isinstance(losses, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                               and math.isfinite(x) for x in losses):
        return None
    counts = {k: partial.get(k, 0) for k in ("skipped_updates", "attempt")}
    if any(isinstance(v, bool) or not isinstance(v, int) or v < 0 for v in counts.values()):
        return None
    return {"step": step, "losses": [float(x) for x in losses], **counts}


def _last_epoch(history) -> int:
    """The number of the last epoch ``history`` records (0 for none)."""
    numbers = [h["epoch"] for h in history if isinstance(h.get("epoch"), int) and not isinstance(h["epoch"], bool)]
    return max(numbers, default=0)


def _save(model, opt, out_dir: Path, settings: TrainSettings, step: int, history, phases=(), partial=None,
          data_state=None) -> None:
    """``last.ckpt``: the official keys (``epoch``: the last completed epoch's number), the step,
    the history, this phase's settings, every phase's (``phases``), saved mid-epoch the epoch's
    losses so far (``partial_epoch``), and what the source of samples needs to go on as it was
    (``data_state``: the world generator's pool, :meth:`~.data.WorldSource.state`)."""
    last = out_dir / "last.ckpt"
    check_trained_weights(model, step, last)  # never a checkpoint that no loader would take
    extra = {"partial_epoch": partial} if partial else {}
    if data_state is not None:
        extra[DATA_STATE_KEY] = data_state
    save_checkpoint(model, last, epoch=_last_epoch(history), optimizer=opt, step=step,
                    history=history, settings=asdict(settings), phases=list(phases), **extra)
    if settings.keep_checkpoints:
        with atomic_path(out_dir / f"step{step}.ckpt") as tmp:  # never half-written, never through a link
            shutil.copyfile(last, tmp)
