"""`racer train`: GateNet on a rendered data set, with the paper's loss and augmentation.

Loss: bce_weight * binary cross-entropy + dice_weight * soft-Dice (the paper's "weighted
combination"); the cross-entropy may weigh gate pixels positive_weight times a background pixel
(the thin frames of distant gates are few pixels, and most of what a small network loses).
Adam with cosine decay. A checkpoint after every epoch (`last.pt`, and `best.pt` for the best
validation IoU) holds the model, the optimiser, the epoch and the generators' states, so
`--resume` continues exactly and `--init` fine-tunes from another checkpoint's weights (or
grows a smaller network's, racer.training.gatenet.grow_from). Seeded: the same data, seed and
threads give the same weights.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from racer.errors import RacerError
from racer.outputs import json_text
from racer.training.augment import AugmentParams, augment
from racer.vision.config import CONFIGS, GateNetConfig
from racer.training.dataset import data_mask_shows, list_pairs, read_pair
from racer.training.gatenet import GateNet, build_gatenet, grow_from, load_pretrained_encoder
from racer.vision.preprocess import centre_crop_square, iou

import cv2

EVAL_PX = 360  # IoU is measured at the paper's mask resolution, whatever the network's input


class TrainError(RacerError):
    """Training cannot start or continue (bad data set, checkpoint or options)."""


@dataclass(frozen=True)
class TrainOptions:
    config: str = "lite"
    epochs: int = 20
    batch_size: int = 16
    learning_rate: float = 2e-3
    weight_decay: float = 1e-5
    bce_weight: float = 0.5
    dice_weight: float = 0.5
    positive_weight: float = 1.0
    # Overrides of the named config: four filter counts taken as they are (width 1), and the
    # convolutions per level; how a grown network's intermediate sizes are trained.
    filters: tuple[int, int, int, int] | None = None
    convs_per_level: tuple[int, int, int, int] | None = None
    seed: int = 0
    threads: int = 2
    max_train: int | None = None
    augment: AugmentParams = field(default_factory=AugmentParams)


def soft_dice_loss(prob: torch.Tensor, target: torch.Tensor, eps: float = 1.0) -> torch.Tensor:
    dims = (1, 2, 3)
    inter = (prob * target).sum(dims)
    return (1 - (2 * inter + eps) / (prob.sum(dims) + target.sum(dims) + eps)).mean()


def loss_fn(logits: torch.Tensor, target: torch.Tensor, opts: TrainOptions) -> torch.Tensor:
    pos = None if opts.positive_weight == 1.0 else torch.tensor(opts.positive_weight, dtype=logits.dtype)
    bce = F.binary_cross_entropy_with_logits(logits, target, pos_weight=pos)
    return opts.bce_weight * bce + opts.dice_weight * soft_dice_loss(torch.sigmoid(logits), target)


class SquareCache:
    """Training images centre-cropped and resized once to `size_px` squares, kept in memory."""

    def __init__(self, root: Path, split: str, size_px: int, limit: int | None = None) -> None:
        pairs = list_pairs(root, split)
        if limit is not None:
            pairs = pairs[:limit]
        if not pairs:
            raise TrainError(f"{root}: the {split} split holds no samples (make it with `racer dataset make`)")
        self.images = np.empty((len(pairs), size_px, size_px, 3), dtype=np.uint8)
        self.masks = np.empty((len(pairs), size_px, size_px), dtype=np.uint8)
        for k, p in enumerate(pairs):
            img, mask = read_pair(p)
            self.images[k] = cv2.resize(centre_crop_square(img), (size_px, size_px), interpolation=cv2.INTER_AREA)
            self.masks[k] = cv2.resize(centre_crop_square(mask), (size_px, size_px), interpolation=cv2.INTER_AREA)

    def __len__(self) -> int:
        return len(self.images)


def _to_tensor(images: np.ndarray) -> torch.Tensor:
    """uint8 (N, S, S, 3) to float (N, 3, S, S) in [0, 1], channels-last in memory (twice as
    fast as the default layout on the CPU for GateNet's narrow layers)."""
    t = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2)
    return t.float().div_(255.0).contiguous(memory_format=torch.channels_last)


def predict_probabilities(model: torch.nn.Module, images: np.ndarray, batch: int = 32) -> np.ndarray:
    """(N, S, S) probabilities for uint8 images (N, S, S, 3) at the network's input size."""
    out = []
    model.eval()
    with torch.no_grad():
        for k in range(0, len(images), batch):
            out.append(model(_to_tensor(images[k : k + batch]))[:, 0].numpy())
    return np.concatenate(out) if out else np.zeros((0,) + images.shape[1:3], dtype=np.float32)


def mean_iou_at(prob: np.ndarray, masks: np.ndarray, eval_px: int = EVAL_PX) -> float:
    """Mean IoU of probabilities (N, S, S) against 0/255 masks (N, M, M), both brought to
    eval_px: probabilities bilinearly, thresholded at 0.5; masks by area, at half."""
    scores = []
    for p, m in zip(prob, masks):
        pp = cv2.resize(p, (eval_px, eval_px), interpolation=cv2.INTER_LINEAR) >= 0.5
        mm = cv2.resize(m, (eval_px, eval_px), interpolation=cv2.INTER_AREA) >= 128
        scores.append(iou(pp, mm))
    return float(np.mean(scores)) if scores else float("nan")


def _save(path: Path, payload: dict) -> None:
    tmp = path.with_suffix(".part")
    torch.save(payload, tmp)
    tmp.replace(path)


def load_checkpoint(path: Path) -> dict:
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)  # a checkpoint is data: never code from a user's file
    except FileNotFoundError:
        raise TrainError(f"{path}: no such checkpoint") from None
    except Exception as exc:  # noqa: BLE001 - any unreadable file becomes one clear error
        raise TrainError(f"{path}: not a readable GateNet checkpoint ({exc.__class__.__name__})") from None
    if not isinstance(ck, dict) or "model" not in ck or "config" not in ck:
        raise TrainError(f"{path}: not a GateNet checkpoint (no model weights and config)")
    return ck


def model_from_checkpoint(path: Path) -> GateNet:
    ck = load_checkpoint(path)
    model = build_gatenet(GateNetConfig.from_dict(ck["config"]))
    model.load_state_dict(ck["model"])
    return model.eval()


def network_config(opts: TrainOptions) -> GateNetConfig:
    """The named config with the options' overrides."""
    config = CONFIGS[opts.config]
    if config.encoder != "plain" and (opts.filters is not None or opts.convs_per_level is not None):
        raise TrainError(f"config {opts.config!r} has a fixed pretrained encoder: --filters and --convs do not apply to it")
    try:
        if opts.filters is not None:
            config = replace(config, filters=tuple(opts.filters), width=1.0)
        if opts.convs_per_level is not None:
            config = replace(config, convs_per_level=tuple(opts.convs_per_level))
    except ValueError as exc:
        raise TrainError(f"config {opts.config!r} with these overrides: {exc}") from None
    return config


def check_run_folder(out_dir: Path, resume: Path | None) -> Path:
    """The run folder a training writes: never another run's checkpoints (unless resuming
    from this very folder), never a link."""
    out_dir = Path(out_dir)
    if out_dir.is_symlink():
        raise TrainError(f"{out_dir}: is a symbolic link; give the folder itself")
    held = [n for n in ("last.pt", "best.pt", "history.json") if (out_dir / n).exists() or (out_dir / n).is_symlink()]
    resuming_here = resume is not None and Path(resume).resolve().parent == out_dir.resolve()
    if held and not resuming_here:
        raise TrainError(f"{out_dir}: holds {', '.join(held)} of another run; choose a new --out, or --resume {out_dir / 'last.pt'} to continue it (racer never overwrites a run)")
    return out_dir


def train(data: Path, out_dir: Path, opts: TrainOptions, resume: Path | None = None, init: Path | None = None,
          report: Callable[[str], None] = print, batch_progress: Callable[[int, float], None] | None = None) -> dict:
    """Trains and returns the history; checkpoints in out_dir (last.pt, best.pt)."""
    if opts.config not in CONFIGS:
        raise TrainError(f"unknown config {opts.config!r} (have: {', '.join(CONFIGS)})")
    if resume is not None and init is not None:
        raise TrainError("--resume continues a run and --init starts a new one from other weights: give one")
    out_dir = check_run_folder(out_dir, resume)
    torch.set_num_threads(opts.threads)
    # Weight decay drives weights into float32 denormals, which the CPU computes many times
    # slower (our first 12-epoch run slowed from 80 s to 300 s an epoch); flush them to zero.
    torch.set_flush_denormal(True)
    torch.manual_seed(opts.seed)
    config = replace(network_config(opts), mask_shows=data_mask_shows(data))
    init_ck = load_checkpoint(init) if init is not None else None  # checked before the data set is read
    if init_ck is not None and GateNetConfig.from_dict(init_ck["config"]).encoder != config.encoder:
        raise TrainError(f"{init}: checkpoint is of config {init_ck['config']['name']!r}, whose encoder is not {config.name!r}'s: it cannot start it")
    size = config.input_size_px
    cache_px = min(2 * size, 400)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    train_set = SquareCache(data, "train", cache_px, opts.max_train)
    val_set = SquareCache(data, "val", cache_px, None if opts.max_train is None else max(8, opts.max_train // 4))
    val_inputs = np.stack([cv2.resize(im, (size, size), interpolation=cv2.INTER_AREA) for im in val_set.images])

    model = build_gatenet(config).to(memory_format=torch.channels_last)
    optim = torch.optim.Adam(model.parameters(), lr=opts.learning_rate, weight_decay=opts.weight_decay)
    steps_per_epoch = max(1, len(train_set) // opts.batch_size)
    sched = torch.optim.lr_scheduler.LambdaLR(optim, lambda s: 0.5 * (1 + math.cos(math.pi * min(s / (opts.epochs * steps_per_epoch), 1.0))))
    rng = np.random.default_rng(opts.seed)
    start_epoch, history, best = 0, [], -1.0
    if resume is not None:
        ck = load_checkpoint(resume)
        if GateNetConfig.from_dict(ck["config"]) != config:
            asked = config.to_dict()
            diff = "; ".join(f"{k} {ck['config'].get(k)!r} in it, {v!r} asked" for k, v in asked.items() if ck["config"].get(k) != v)
            raise TrainError(f"{resume}: resuming needs the checkpoint's own network ({diff[:240]})")
        model.load_state_dict(ck["model"])
        optim.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        rng.bit_generator.state = ck["rng"]
        torch.set_rng_state(ck["torch_rng"])
        start_epoch, history, best = ck["epoch"], ck["history"], ck["best_val_iou"]
        if start_epoch >= opts.epochs:
            raise TrainError(f"{resume}: already trained {start_epoch} epochs; --epochs {opts.epochs} leaves none to run (ask for more)")
        report(f"resumed from {resume} after epoch {start_epoch}")
    elif init_ck is not None:
        ck = init_ck
        old = GateNetConfig.from_dict(ck["config"])
        if old.weights_fit(config):  # whatever masks they learned, and at whatever input size
            model.load_state_dict(ck["model"])
            report(f"fine-tuning from the weights of {init}" + (f" (trained at {old.input_size_px} px)" if old.input_size_px != config.input_size_px else ""))
        else:
            # A deeper config may start from a shallower one's weights (see grow_from).
            try:
                added = grow_from(model, ck["model"], old)
            except ValueError as exc:
                raise TrainError(f"{init}: checkpoint is of config {ck['config']['name']!r}, asked {config.name!r} ({exc})") from None
            report(f"fine-tuning from the weights of {init}, grown from channels {old.channels} and convolutions "
                   f"{old.convs} to {config.channels} and {config.convs} ({added} new convolutions start as identities)")
    elif config.encoder != "plain":
        report(f"encoder from ImageNet weights ({load_pretrained_encoder(model)} tensors of EfficientNet-Lite0)")

    for epoch in range(start_epoch, opts.epochs):
        model.train()
        order = rng.permutation(len(train_set))
        t0 = time.perf_counter()
        losses = []
        for b in range(steps_per_epoch):
            sel = order[b * opts.batch_size : (b + 1) * opts.batch_size]
            imgs = np.empty((len(sel), size, size, 3), dtype=np.uint8)
            msks = np.empty((len(sel), 1, size, size), dtype=np.float32)
            for j, k in enumerate(sel):
                imgs[j], m = augment(train_set.images[k], train_set.masks[k], size, rng, opts.augment)
                msks[j, 0] = m
            logits = model.logits(_to_tensor(imgs))
            loss = loss_fn(logits, torch.from_numpy(msks).contiguous(memory_format=torch.channels_last), opts)
            optim.zero_grad()
            loss.backward()
            optim.step()
            sched.step()
            losses.append(loss.item())
            if batch_progress:
                batch_progress(1, float(np.mean(losses[-20:])))
        val_iou = mean_iou_at(predict_probabilities(model, val_inputs), val_set.masks)
        entry = {"epoch": epoch + 1, "loss": float(np.mean(losses)), "val_iou": val_iou, "seconds": time.perf_counter() - t0}
        history.append(entry)
        report(f"epoch {epoch + 1}/{opts.epochs}  loss {entry['loss']:.4f}  val IoU {val_iou:.3f}  ({entry['seconds']:.0f} s)")
        payload = {"model": model.state_dict(), "optimizer": optim.state_dict(), "scheduler": sched.state_dict(),
                   "config": config.to_dict(), "options": _options_dict(opts), "epoch": epoch + 1, "history": history,
                   "best_val_iou": max(best, val_iou), "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
                   "data": str(data)}
        _save(out_dir / "last.pt", payload)
        if val_iou > best:
            best = val_iou
            _save(out_dir / "best.pt", payload)
    (out_dir / "history.json").write_text(json_text(history, indent=1))
    return {"history": history, "best_val_iou": best, "checkpoint": str(out_dir / "best.pt")}


def _options_dict(opts: TrainOptions) -> dict:
    d = asdict(opts)
    d["augment"] = asdict(opts.augment)
    return d
