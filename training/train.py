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
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from ucsnet_deploy.common.config import UCSNetConfig
from ucsnet_deploy.common.errors import CheckpointError, UcsError
from ucsnet_deploy.common.fsutil import atomic_path
from ucsnet_deploy.models import UCSNet, save_checkpoint
from ucsnet_deploy.models.checkpoint import check_weights, extract_state_dict, match_state_dict, read_checkpoint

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


#: Consecutive non-finite updates after which training stops instead of skipping another.
MAX_SKIPPED_IN_A_ROW = 5


def _finite_update(loss, model) -> bool:
    """Whether the loss and every gradient are finite (one host synchronisation per step, not one a tensor)."""
    checks = [torch.isfinite(loss).all()] + [torch.isfinite(p.grad).all() for p in model.parameters()
                                             if p.grad is not None]
    return bool(torch.stack(checks).all())


#: The files ucs-train's modes write into OUT, besides ``step{N}.ckpt`` and hidden lock files and
#: temporaries: training's last checkpoint, --average's mean, --validate's figures.
TRAINING_OUT_FILES = ("last.ckpt", "average.ckpt", "validation.json")


def check_training_out(out_dir, resume=None) -> None:
    """Refuse an ``OUT`` that holds another run's checkpoints: training would write its own
    ``last.ckpt`` over them and mix its ``step{N}.ckpt`` among theirs. Continuing the run in it
    (``resume`` a checkpoint inside ``OUT``) is what may write there."""
    out_dir = Path(out_dir)
    if resume is not None and not Path(resume).is_file():
        raise UcsError(f"--resume {resume}: no such checkpoint file" + (" (a directory)" if Path(resume).is_dir() else ""))
    if out_dir.exists() and not out_dir.is_dir():
        raise UcsError(f"{out_dir}: exists and is not a directory; OUT is the folder the checkpoints are written to")
    if not out_dir.is_dir():
        return
    # What ucs-train writes there (hidden names: its lock files and temporaries); anything else
    # is someone's, and a run would add its checkpoints among them.
    foreign = sorted(p.name for p in out_dir.iterdir()
                     if not (p.name.startswith(".") or p.name in TRAINING_OUT_FILES
                             or (p.name.startswith("step") and p.name.endswith(".ckpt"))))
    if foreign:
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise UcsError(f"{out_dir}: holds {len(foreign)} entr{'y' if len(foreign) == 1 else 'ies'} ucs-train does "
                       f"not write ({shown}); train into an empty folder, or a folder of ucs-train's")
    held = sorted(p.name for p in out_dir.glob("*.ckpt") if p.name == "last.ckpt" or p.name.startswith("step"))
    if held and not (resume is not None and Path(resume).resolve().parent == out_dir.resolve()):
        shown = ", ".join(held[:3]) + (", ..." if len(held) > 3 else "")
        raise UcsError(f"{out_dir}: holds the checkpoints of a run ({shown}); continue it with --resume "
                       f"{out_dir / 'last.ckpt'}, or train into an empty folder")


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else f"a {type(value).__name__}"


def _load_optimizer(opt, state, path) -> None:
    """Load the checkpoint's ``optimizer`` into ``opt`` (Adam over UCS-Net's parameters), refusing,
    naming the key, a state that does not fit: one the first update would fail on (or write NaN
    into the weights from)."""
    def refuse(why):
        raise CheckpointError(f"{path}: key 'optimizer' {why}; resume from a checkpoint ucs-train wrote "
                              "(its Adam state over UCS-Net's parameters)")

    if not isinstance(state, dict):
        refuse(f"is {_shown(state)}, not a state_dict")
    try:
        opt.load_state_dict(state)
    except (ValueError, KeyError, TypeError, IndexError, AttributeError, RuntimeError) as exc:
        refuse(f"does not fit this network ({type(exc).__name__}: {' '.join(str(exc).split())[:160]})")
    for g in opt.param_groups:
        betas = g.get("betas")
        if not (isinstance(betas, (tuple, list)) and len(betas) == 2
                and all(isinstance(b, (int, float)) and 0 <= b < 1 for b in betas)):
            refuse(f"has betas {_shown(betas)}, expected two numbers in [0, 1)")
        for key in ("eps", "weight_decay"):
            v = g.get(key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                refuse(f"has {key} {_shown(v)}, expected a finite number >= 0")
    for i, p in enumerate(q for g in opt.param_groups for q in g["params"]):
        st = opt.state.get(p)
        if not st:
            continue
        step = st.get("step")
        if not (isinstance(step, torch.Tensor) and step.numel() == 1 and bool(torch.isfinite(step).all())
                and float(step) >= 0) and not (isinstance(step, (int, float)) and not isinstance(step, bool)
                                               and math.isfinite(step) and step >= 0):
            refuse(f"has step {_shown(step)} for parameter {i}, expected a count >= 0")
        for key in ("exp_avg", "exp_avg_sq"):
            t = st.get(key)
            if not isinstance(t, torch.Tensor) or tuple(t.shape) != tuple(p.shape):
                got = f"shape {tuple(t.shape)}" if isinstance(t, torch.Tensor) else _shown(t)
                refuse(f"has {key} of parameter {i} as {got}, expected shape {tuple(p.shape)}")
            if not bool(torch.isfinite(t).all()):
                refuse(f"has non-finite values in {key} of parameter {i}")


def load_resume(resume, model, opt, steps: int) -> tuple[int, list]:
    """Load the checkpoint ``resume`` into ``model`` and ``opt``; its ``(step, history)``. Refused,
    naming the file and key: weights that are not finite or not UCS-Net's, a ``step`` that is not
    a count, a ``history`` that is not a list of epoch records, an optimizer state that does not
    fit, and a ``step`` at or past ``steps`` (nothing would be trained, nor written)."""
    obj = read_checkpoint(resume)
    state = extract_state_dict(obj, resume)
    check_weights(state, resume)
    match_state_dict(model, state, resume)
    step, history = 0, []
    if isinstance(obj, dict):
        step = obj.get("step", 0)
        if isinstance(step, bool) or not isinstance(step, int) or step < 0:
            raise CheckpointError(f"{resume}: key 'step' is {_shown(step)}, expected a whole number >= 0 "
                                  "(the optimizer steps the run had done)")
        history = obj.get("history")
        history = [] if history is None else history
        if not isinstance(history, list) or not all(isinstance(h, dict) for h in history):
            raise CheckpointError(f"{resume}: key 'history' is {_shown(history)}, expected a list of epoch "
                                  "records (dicts)")
        if obj.get("optimizer") is not None:
            _load_optimizer(opt, obj["optimizer"], resume)
    if step >= steps:
        raise UcsError(f"{resume} is at step {step}, --steps {steps} leaves nothing to train: give a larger --steps")
    return step, list(history)


def _model_and_optimizer(settings: TrainSettings, config: UCSNetConfig | None = None, device="cpu"):
    """The network on ``device`` and its Adam (a state loaded into it lands on that device)."""
    model = UCSNet(config).to(device)
    return model, torch.optim.Adam(model.parameters(), lr=settings.lr, betas=(0.9, 0.999))


def check_resume(resume, settings: TrainSettings, config: UCSNetConfig | None = None) -> None:
    """Refuse, before any scene is generated, a checkpoint :func:`train` could not continue
    (:func:`load_resume`); it is loaded into a network of its own."""
    load_resume(resume, *_model_and_optimizer(settings, config), settings.steps)


def train(source, out_dir, settings: TrainSettings, config: UCSNetConfig | None = None,
          resume=None, val_samples=(), log=print) -> Path:
    """Train on ``source`` (an object with ``sample(rng, batch) -> list[dict]``); returns the last checkpoint."""
    out_dir = Path(out_dir)
    check_training_out(out_dir, resume)
    out_dir.mkdir(parents=True, exist_ok=True)
    if settings.threads:
        torch.set_num_threads(settings.threads)
    torch.manual_seed(settings.seed)
    rng = np.random.default_rng(settings.seed)
    check_device(settings.device)
    model, opt = _model_and_optimizer(settings, config, settings.device)
    step = 0
    history = []
    if resume:
        step, history = load_resume(resume, model, opt, settings.steps)
        rng = np.random.default_rng([settings.seed, step])
        log(f"resumed from {resume} at step {step}")
    model.autocast_dtype = torch.bfloat16 if settings.bf16 else None
    model.fp32_stages = set(settings.fp32_stages)
    model.train()
    t0 = time.perf_counter()
    last = out_dir / "last.ckpt"
    from tqdm import tqdm

    bar = tqdm(total=settings.steps, initial=step, unit="step", disable=None)
    try:
        with _stop_requests() as stop:
            _train_steps(model, opt, source, settings, rng, val_samples, out_dir, bar, step, history, t0, stop)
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


def _train_steps(model, opt, source, settings, rng, val_samples, out_dir, bar, step, history, t0, stop=()):
    """The training loop of :func:`train`. Where ``stop`` has been asked (:func:`_stop_requests`),
    the steps since the last epoch are saved (``last.ckpt``, and ``step{N}.ckpt`` with
    ``keep_checkpoints``) and KeyboardInterrupt is raised."""
    last = out_dir / "last.ckpt"
    losses = []
    skipped = in_a_row = 0  # updates skipped this epoch, and in a row
    saved = step
    while step < settings.steps:
        if stop:
            if step > saved:
                _save(model, opt, out_dir, settings, step, history)
                bar.write(f"stopped ({stop[0]}) at step {step}: wrote {last}")
            raise KeyboardInterrupt
        for g in opt.param_groups:
            g["lr"] = learning_rate(step, settings)
        imgs, K, E, gt, dmin, dmax = _batch_tensors(source.sample(rng, settings.batch), settings.device)
        outs = model(imgs, K, E, dmin, dmax)
        unit = (dmax - dmin) / model.config.depth_interval_factor if settings.loss_in_intervals else None
        loss, per_stage = stage_loss(outs, gt, dmin, dmax, unit)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if not _finite_update(loss, model):
            # A non-finite loss or gradient (a bf16 overflow) would make Adam write NaN into the
            # weights and every later step fail: the update is skipped and the step retried with
            # the next sample; a run that keeps failing stops, its last checkpoint untouched.
            opt.zero_grad(set_to_none=True)
            skipped += 1
            in_a_row += 1
            bar.write(f"step {step + 1}: non-finite loss or gradient, update skipped ({in_a_row} in a row)")
            if in_a_row >= MAX_SKIPPED_IN_A_ROW:
                kept = f"{last} holds the last completed epoch" if last.exists() else "no checkpoint was written"
                raise UcsError(f"step {step + 1}: {in_a_row} updates in a row had a non-finite loss or gradient; "
                               f"training stopped, {kept} (try --fp32-stages 1,2,3 or --no-bf16)")
            continue
        in_a_row = 0
        opt.step()
        step += 1
        losses.append(float(loss.detach()))
        bar.update(1)
        if step % settings.steps_per_epoch == 0 or step == settings.steps:
            epoch = math.ceil(step / settings.steps_per_epoch)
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
            _save(model, opt, out_dir, settings, step, history)
            saved = step


def _save(model, opt, out_dir: Path, settings: TrainSettings, step: int, history) -> None:
    last = out_dir / "last.ckpt"
    save_checkpoint(model, last, epoch=math.ceil(step / settings.steps_per_epoch), optimizer=opt, step=step,
                    history=history, settings=asdict(settings))
    if settings.keep_checkpoints:
        with atomic_path(out_dir / f"step{step}.ckpt") as tmp:  # never half-written, never through a link
            shutil.copyfile(last, tmp)
