"""Training: the paper's schedule, exact resume, TensorBoard, mixed precision and DDP on CUDA.

Determinism: the model is initialised from ``seed``; the order of the
samples of epoch ``e`` comes from a generator seeded with ``(seed, e)`` and
the augmentation of sample ``i`` from ``(seed, e, i)``. A checkpoint is
written after every epoch (``last.pt``, and ``best.pt`` on a new best
validation loss); ``resume`` reloads the model, optimiser, scheduler, scaler,
counters and random states and replays exactly what an uninterrupted run
does from the next epoch on.

Multi-GPU / multi-node / multi-process CPU: launch with PyTorch's ``torchrun``
(it sets ``WORLD_SIZE``, ``RANK``, ``LOCAL_RANK``; NCCL on CUDA, gloo on the
CPU). The epoch's order is cut to a multiple of ``WORLD_SIZE`` and each
process takes every ``WORLD_SIZE``-th sample of it, so every rank runs the
same number of optimiser steps; a non-finite loss on any rank skips the step
on all. Validation runs outside the DDP wrapper, after rank 0's BatchNorm
statistics are broadcast (so every rank validates the weights rank 0 saves):
rank ``r`` takes batches ``r, r + WORLD_SIZE, ...`` of the single-process
validation batches, and the loss is the image-weighted mean over all ranks
(all-reduced sum and count), so it equals the single-process value and every
rank takes the same lr, early-stop and best-checkpoint decision. Only rank 0
writes (checkpoints, log, TensorBoard, config.json); its log ends with
``{"final_weights_sha256": [one per rank]}`` (:func:`weights_sha256` of each
rank's final ``state_dict``, gathered across ranks: all equal). :func:`train`
destroys the process group it created.
"""
from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Subset
from tqdm import tqdm

from ..data.dataset import Source, SVLD3DDataset, collate
from ..losses import CenterLoc3DLoss
from ..model import CenterLoc3D, freeze_backbone
from .checkpoint import (ENSEMBLE_KEY, best_state, is_ensemble, load_checkpoint, model_state, rng_state,
                         save_checkpoint, set_rng_state)
from .config import TrainConfig
from .precision import describe as describe_precision
from .precision import training_precision
from .weight_average import WeightAverage

log = logging.getLogger(__name__)


class TrainingDiverged(RuntimeError):
    """Too many non-finite losses in a row."""


@dataclass
class TrainResult:
    epochs_run: int
    best_val_loss: float
    stopped_early: bool
    out_dir: Path


def _sources(sections) -> list[Source]:
    return [Source(root=s.root, split=s.split, flat_list=s.flat_list, weight=s.weight) for s in sections]


def build_datasets(cfg: TrainConfig, allow_shared_val: bool = False):
    """``(train, val)`` datasets: ``val`` sources, or a fixed-seed 9:1 split of the training sources.

    ``val`` sources that hold training images are refused (:func:`check_disjoint`) unless
    ``allow_shared_val`` (benchmarks that only time steps on one small folder).
    """
    d = cfg.data
    common = dict(input_size=d.input_size, resize=d.resize, crop=d.crop, far_stretch=d.far_stretch,
                  max_objects=d.max_objects, centroid=d.centroid, seed=cfg.seed)
    train = SVLD3DDataset(_sources(d.train), augment=cfg.augment.to_augment(), **common)
    if d.val:
        val = SVLD3DDataset(_sources(d.val), augment=None, **common)
        if not allow_shared_val:
            check_disjoint(train, val)
        return train, val
    plain = SVLD3DDataset(_sources(d.train), augment=None, **common)
    order = np.random.default_rng(cfg.seed).permutation(len(train))
    n_val = max(1, int(round(d.val_fraction * len(train))))
    if len(train) - n_val < 1:
        raise ValueError(f"{len(train)} training images are too few to hold {n_val} out for validation")
    return Subset(train, sorted(order[n_val:].tolist())), Subset(plain, sorted(order[:n_val].tolist()))


def check_disjoint(train, val) -> None:
    """Refuse validation images that are also training images (same file): the validation loss would choose
    the lr, the early stop and best.pt on frames the model learns from."""
    seen = {e.image.resolve() for e in train.entries}
    shared = sorted(str(e.image) for e in val.entries if e.image.resolve() in seen)
    if shared:
        raise ValueError(f"data.val shares {len(shared)} of its {len(val.entries)} images with data.train "
                         f"(e.g. {shared[0]}): validate on frames that are not trained on, e.g. split: val "
                         f"against split: train, not trainval")


def _base(ds):
    return ds.dataset if isinstance(ds, Subset) else ds


def epoch_order(ds, epoch: int, seed: int) -> list[int]:
    """Indices of ``ds`` for one epoch: weighted by source when weights differ, else a permutation."""
    base = _base(ds)
    idx = np.asarray(ds.indices) if isinstance(ds, Subset) else np.arange(len(ds))
    g = torch.Generator().manual_seed(int(np.random.SeedSequence([seed, epoch]).generate_state(1)[0]))
    weights = np.array([base.sources[base.entries[i].source].weight for i in idx], dtype=np.float64)
    if np.allclose(weights, weights[0]):
        return torch.randperm(len(idx), generator=g).tolist()
    counts = {s: np.sum([base.entries[i].source == s for i in idx]) for s in set(base.entries[i].source for i in idx)}
    w = torch.tensor([weights[j] / counts[base.entries[i].source] for j, i in enumerate(idx)])
    return torch.multinomial(w, len(idx), replacement=True, generator=g).tolist()


class _Ordered(torch.utils.data.Sampler):
    def __init__(self, order):
        self.order = order

    def __iter__(self):
        return iter(self.order)

    def __len__(self):
        return len(self.order)


def _distributed() -> tuple[int, int]:
    return int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1))


def _to(targets: dict, device) -> dict:
    return {k: v.to(device, non_blocking=True) for k, v in targets.items()}


def weights_sha256(state_dict: dict) -> str:
    """SHA-256 over the names and raw bytes (contiguous, on the CPU) of a ``state_dict``'s tensors, in order."""
    h = hashlib.sha256()
    for name, value in state_dict.items():
        t = value.detach().cpu().contiguous().reshape(-1)
        h.update(f"{name}:{t.dtype}:{tuple(value.shape)};".encode())
        h.update(t.view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


class Trainer:
    """Runs a :class:`TrainConfig` into ``out_dir``."""

    def __init__(self, cfg: TrainConfig, out_dir, init_from=None, progress: bool = True, allow_shared_val: bool = False):
        self.cfg, self.out = cfg, Path(out_dir)
        self.rank, self.world = _distributed()
        self.device = torch.device(f"cuda:{int(os.environ.get('LOCAL_RANK', 0))}" if torch.cuda.is_available() else "cpu")
        self.owns_process_group = False  # True: close() destroys the process group this trainer created
        if self.world > 1:
            if self.device.type == "cuda":
                torch.cuda.set_device(self.device)  # object collectives on NCCL use the current device
            if not torch.distributed.is_initialized():
                torch.distributed.init_process_group("nccl" if self.device.type == "cuda" else "gloo")
                self.owns_process_group = True
        self.progress = progress and self.rank == 0
        torch.manual_seed(cfg.seed)
        np.random.seed(cfg.seed % 2**32)
        self.train_ds, self.val_ds = build_datasets(cfg, allow_shared_val)
        if len(self.train_ds) < self.world:
            self.close()
            raise ValueError(f"{len(self.train_ds)} training images are too few for {self.world} processes")
        self.model = CenterLoc3D.from_config(cfg.model).to(self.device)
        if init_from:
            self.load_weights(init_from)
        self.memory_format = torch.channels_last if cfg.schedule.channels_last else torch.contiguous_format
        self.model = self.model.to(memory_format=self.memory_format)
        self.net = self.model
        if self.world > 1:
            self.net = torch.nn.parallel.DistributedDataParallel(self.model, find_unused_parameters=True)
        self.criterion = CenterLoc3DLoss.from_config(cfg.loss)
        s = cfg.schedule
        self.average = WeightAverage(self.model, s.ema_decay) if s.ema_decay else None
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=s.lr, weight_decay=s.weight_decay)
        self.scheduler = self._build_scheduler()
        cuda = self.device.type == "cuda"
        # CUDA: schedule.amp; CPU: schedule.cpu_bf16 (default false: float32; auto: bfloat16 where native). run() prints
        # and logs the choice and its reason.
        self.precision = training_precision(s, self.device.type)
        if self.world > 1 and not cuda:  # every rank alike: bfloat16 only if every rank's choice is bfloat16
            flag = torch.tensor([float(self.precision["precision"] == "bfloat16")])
            torch.distributed.all_reduce(flag, op=torch.distributed.ReduceOp.MIN)
            if self.precision["precision"] == "bfloat16" and flag.item() == 0:
                self.precision = dict(self.precision, precision="float32",
                                      reason=self.precision["reason"] + "; float32: another rank chose float32")
        self.amp = self.precision["precision"] != "float32"
        self.amp_dtype = torch.float16 if cuda else torch.bfloat16
        self.scaler = torch.amp.GradScaler("cuda", enabled=self.amp and cuda)
        self.epoch, self.step, self.best, self.bad_epochs, self.nonfinite = 0, 0, math.inf, 0, 0
        self.writer = None

    def _build_scheduler(self):
        """ReduceLROnPlateau (the paper) or step drops, stepped per epoch; warm-up + cosine stepped per optimiser step."""
        s, sched = self.cfg.schedule, torch.optim.lr_scheduler
        if s.lr_schedule == "plateau":
            return sched.ReduceLROnPlateau(self.optimizer, mode="min", factor=s.plateau_factor, patience=s.plateau_patience)
        if s.lr_schedule == "step":
            return sched.MultiStepLR(self.optimizer, milestones=list(s.step_epochs), gamma=s.step_factor)
        total = sum(self._steps_in_epoch(e) for e in range(s.epochs))
        warmup = min(s.warmup_steps, max(total - 1, 0))
        cosine = sched.CosineAnnealingLR(self.optimizer, T_max=max(total - warmup, 1), eta_min=s.min_lr)
        if not warmup:
            return cosine
        ramp = sched.LinearLR(self.optimizer, start_factor=1.0 / (warmup + 1), total_iters=warmup)
        return sched.SequentialLR(self.optimizer, [ramp, cosine], milestones=[warmup])

    def _epoch_batch(self, epoch: int) -> tuple[bool, int]:
        """``(backbone frozen, batch size)`` of ``epoch``."""
        s = self.cfg.schedule
        frozen = epoch < s.frozen_epochs
        return frozen, s.batch_size_frozen if frozen else s.batch_size

    def _epoch_samples(self, batch: int) -> int:
        """Samples of an epoch over all ranks: the training set (an epoch order is as long), capped by steps_per_epoch,
        cut to a multiple of the world size (every rank gets as many samples, so runs as many optimiser steps)."""
        n = len(self.train_ds)
        n = min(n, self.cfg.schedule.steps_per_epoch * batch * self.world) if self.cfg.schedule.steps_per_epoch else n
        return n - n % self.world

    def _steps_in_epoch(self, epoch: int) -> int:
        _, batch = self._epoch_batch(epoch)
        n = self._epoch_samples(batch) // self.world  # samples of each rank
        return n // batch if n >= batch else int(n > 0)  # the loader drops the last partial batch unless it is the only one

    # ------------------------------------------------------------------ state
    def load_weights(self, path) -> None:
        """Initialise the model from a checkpoint (``--init-from``: fine-tuning)."""
        state = load_checkpoint(path)
        if is_ensemble(state):
            raise ValueError(f"{path}: an ensemble of {state[ENSEMBLE_KEY]['members']} networks cannot be fine-tuned "
                             f"as one; fine-tune its members (its 'ensemble' record lists them) and build it again")
        weights = state.get("model", state)
        try:
            self.model.load_state_dict(weights)
        except RuntimeError as exc:
            raise ValueError(f"{path}: weights do not fit this model ({str(exc).splitlines()[0]})") from None

    @property
    def eval_model(self) -> torch.nn.Module:
        """The weights validated, drawn and saved as ``model``: the running average with ``schedule.ema_decay``,
        else the trained model (unwrapped)."""
        return self.model if self.average is None else self.average.module

    def state(self) -> dict:
        averaged = {} if self.average is None else {"model_trained": model_state(self.net),
                                                    "ema_updates": self.average.updates}
        return {"model": model_state(self.eval_model), **averaged, "optimizer": self.optimizer.state_dict(),
                "scheduler": self.scheduler.state_dict(), "scaler": self.scaler.state_dict(),
                "epoch": self.epoch, "step": self.step, "best": self.best, "bad_epochs": self.bad_epochs,
                "rng": rng_state(), "config": self.cfg.to_dict()}

    def resume(self) -> None:
        """Continue from ``out_dir/last.pt``."""
        state = load_checkpoint(self.out / "last.pt")
        if (self.average is None) != ("model_trained" not in state):
            raise ValueError(f"{self.out / 'last.pt'}: written {'with' if 'model_trained' in state else 'without'} "
                             f"schedule.ema_decay, resumed {'with' if self.average is not None else 'without'} it")
        try:
            self.model.load_state_dict(state.get("model_trained", state["model"]))
            if self.average is not None:
                self.average.module.load_state_dict(state["model"])
        except RuntimeError as exc:
            raise ValueError(f"{self.out / 'last.pt'}: its weights do not fit this config's model "
                             f"({str(exc).splitlines()[0]}); resume with the config it was trained with, "
                             f"or train into another folder") from None
        if self.average is not None:
            self.average.updates = int(state["ema_updates"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.scheduler.load_state_dict(state["scheduler"])
        self.scaler.load_state_dict(state["scaler"])
        self.epoch, self.step = state["epoch"] + 1, state["step"]
        self.best, self.bad_epochs = state["best"], state["bad_epochs"]
        set_rng_state(state["rng"])

    # ------------------------------------------------------------------ loop
    def _loader(self, ds, order, batch_size: int) -> DataLoader:
        """Batches of ``ds`` in ``order`` (this rank's share already), the last partial batch dropped unless it is the only one."""
        g = torch.Generator().manual_seed(self.cfg.seed)
        return DataLoader(ds, batch_size=batch_size, sampler=_Ordered(order), collate_fn=collate,
                          num_workers=self.cfg.data.workers, generator=g, drop_last=len(order) >= batch_size,
                          persistent_workers=False, pin_memory=self.device.type == "cuda")

    def _log(self, record: dict) -> None:
        if self.rank != 0:
            return
        with open(self.out / "train_log.jsonl", "a", encoding="utf-8") as fh:
            fh.write(json.dumps(record) + "\n")

    def losses(self, images, targets, net=None):
        """``(total loss, {component: loss})`` of a collated batch, the forward of ``net`` (default: the training
        network, DDP-wrapped when distributed) under the configured autocast."""
        images = images.to(self.device, non_blocking=True).to(memory_format=self.memory_format)
        targets = _to(targets, self.device)
        with torch.autocast(device_type=self.device.type, dtype=self.amp_dtype, enabled=self.amp):
            outputs = (self.net if net is None else net)(images)
        outputs = {k: v.float() for k, v in outputs.items()}
        targets["P"] = targets["P"].to(torch.float32)
        targets["input_size"] = torch.tensor(self.cfg.data.input_size, dtype=torch.float32, device=self.device)
        return self.criterion(outputs, targets)

    def optimise(self, loss: torch.Tensor) -> float:
        """One optimiser step on a finite ``loss`` (backward, optional clipping, Adam, per-step lr schedule).

        Returns the learning rate the step used.
        """
        self.optimizer.zero_grad(set_to_none=True)
        self.scaler.scale(loss).backward()
        if self.cfg.schedule.grad_clip:
            self.scaler.unscale_(self.optimizer)
            torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.cfg.schedule.grad_clip)
        lr = self.optimizer.param_groups[0]["lr"]
        self.scaler.step(self.optimizer)
        self.scaler.update()
        if self.average is not None:
            self.average.update(self.model)
        self._advance_lr()
        return lr

    def _advance_lr(self, val_loss: float | None = None) -> None:
        """Step the lr schedule: after each optimiser step (``val_loss`` None: cosine) or after each epoch
        (with its validation loss: plateau and step)."""
        per_step = self.cfg.schedule.lr_schedule == "cosine"
        if per_step != (val_loss is None):
            return
        if self.cfg.schedule.lr_schedule == "plateau":
            self.scheduler.step(val_loss)
        else:
            self.scheduler.step()

    def train_epoch(self) -> float:
        s = self.cfg.schedule
        frozen, batch = self._epoch_batch(self.epoch)
        freeze_backbone(self.model, frozen)
        _base(self.train_ds).set_epoch(self.epoch)
        order = epoch_order(self.train_ds, self.epoch, self.cfg.seed)[: self._epoch_samples(batch)]
        loader = self._loader(self.train_ds, order[self.rank::self.world], batch)
        total, count = 0.0, 0
        bar = tqdm(loader, desc=f"epoch {self.epoch + 1}/{s.epochs}{' (backbone frozen)' if frozen else ''}",
                   disable=not self.progress, dynamic_ncols=True, leave=False)
        for images, targets, metas in bar:
            _base(self.train_ds).note_skipped(metas)  # unreadable images the loader's workers replaced: logged once
            loss, parts = self.losses(images, targets)
            if not self._all_finite(loss):
                self.nonfinite += 1
                self._log({"epoch": self.epoch, "step": self.step, "nonfinite": True})
                log.warning("non-finite loss at epoch %d step %d: step skipped", self.epoch, self.step)
                if self.nonfinite >= s.max_nonfinite_steps:
                    raise TrainingDiverged(f"{self.nonfinite} non-finite losses in a row (epoch {self.epoch + 1}, step {self.step}); "
                                           f"lower schedule.lr or set schedule.grad_clip")
                self.optimizer.zero_grad(set_to_none=True)
                continue
            self.nonfinite = 0
            lr = self.optimise(loss)
            value = float(loss.detach())
            total, count = total + value, count + 1
            record = {"epoch": self.epoch, "step": self.step, "loss": value, **{k: float(v) for k, v in parts.items()},
                      "lr": lr}
            self._log(record)
            if self.writer is not None:
                for k, v in record.items():
                    if k not in ("epoch", "step"):
                        self.writer.add_scalar(f"train/{k}", v, self.step)
            self.step += 1
            bar.set_postfix(loss=f"{value:.3f}", lr=f"{record['lr']:.1e}")
        return total / max(count, 1)

    def _all_finite(self, loss: torch.Tensor) -> bool:
        """Whether ``loss`` is finite on every rank (one rank skipping a DDP backward would hang the others)."""
        finite = bool(torch.isfinite(loss))
        if self.world > 1:
            flag = torch.tensor([float(finite)], device=self.device)
            torch.distributed.all_reduce(flag, op=torch.distributed.ReduceOp.MIN)
            finite = bool(flag.item())
        return finite

    def _sync_buffers(self) -> None:
        """Broadcast rank 0's buffers (BatchNorm statistics), as DDP does before each training forward."""
        if self.world > 1:
            for buffer in self.model.buffers():
                torch.distributed.broadcast(buffer, src=0)

    def validation_batches(self) -> list[list[int]]:
        """This rank's validation batches: every ``WORLD_SIZE``-th of the single-process batches (consecutive
        images; the last partial batch dropped unless it is the only one)."""
        n, b = len(self.val_ds), self.cfg.schedule.batch_size
        batches = [list(range(i, min(i + b, n))) for i in range(0, n, b)]
        if n >= b:
            batches = [x for x in batches if len(x) == b]
        return batches[self.rank::self.world]

    @torch.no_grad()
    def validate(self) -> float:
        """Validation loss: image-weighted mean of the batch losses over every rank's batches (the same number
        on every rank, and the same as one process over all batches).

        Runs the unwrapped model: a DDP forward on unequal shards would leave a rank waiting for the others.
        """
        self._sync_buffers()
        model = self.eval_model
        model.eval()
        loader = self._loader(self.val_ds, [i for batch in self.validation_batches() for i in batch],
                              self.cfg.schedule.batch_size)
        total, n = 0.0, 0
        for images, targets, metas in loader:
            _base(self.val_ds).note_skipped(metas)
            loss, _ = self.losses(images, targets, net=model)
            total, n = total + float(loss) * len(images), n + len(images)
        self.model.train()
        if self.world > 1:
            sums = torch.tensor([total, float(n)], dtype=torch.float64, device=self.device)
            torch.distributed.all_reduce(sums)
            total, n = float(sums[0]), float(sums[1])
        return total / max(n, 1)

    def run(self) -> TrainResult:
        s = self.cfg.schedule
        if self.rank == 0:
            self.out.mkdir(parents=True, exist_ok=True)
            (self.out / "config.json").write_text(json.dumps(self.cfg.to_dict(), indent=2))
            self._log(self.precision)  # the first record of a run (and of each resumed part): no "epoch" / "loss"
            tqdm.write(describe_precision(self.precision))
            if self.cfg.log.tensorboard:
                from torch.utils.tensorboard import SummaryWriter

                self.writer = SummaryWriter(str(self.out / "tensorboard"))
        stopped = False
        self.net.train()
        start_epoch = self.epoch
        while self.epoch < s.epochs:
            t0 = time.perf_counter()
            train_loss = self.train_epoch()
            val_loss = self.validate()
            self._advance_lr(val_loss)
            improved = val_loss < self.best - 1e-9
            self.best = min(self.best, val_loss)
            self.bad_epochs = 0 if improved else self.bad_epochs + 1
            lr = self.optimizer.param_groups[0]["lr"]
            self._log({"epoch": self.epoch, "train_loss": train_loss, "val_loss": val_loss, "lr": lr,
                       "seconds": time.perf_counter() - t0})
            if self.rank == 0:
                if self.writer is not None:
                    self.writer.add_scalar("val/loss", val_loss, self.epoch)
                    self.writer.add_scalar("train/epoch_loss", train_loss, self.epoch)
                    self.writer.add_scalar("lr", lr, self.epoch)
                    self._draw_validation_images()
                state = self.state()
                save_checkpoint(self.out / "last.pt", state)
                if improved:
                    save_checkpoint(self.out / "best.pt", best_state(state))
                if self.progress:
                    tqdm.write(f"epoch {self.epoch + 1}/{s.epochs}: train {train_loss:.4f}  val {val_loss:.4f}  "
                               f"lr {lr:.1e}{'  (best)' if improved else ''}")
            self.epoch += 1
            if self.bad_epochs >= s.early_stop_patience:
                stopped = True
                if self.progress:
                    tqdm.write(f"early stop: no validation improvement for {self.bad_epochs} epochs")
                break
        if self.world > 1:  # every rank's final weights, gathered: a check that the replicas stayed identical
            digests = [None] * self.world
            torch.distributed.all_gather_object(digests, weights_sha256(model_state(self.model)))
            self._log({"final_weights_sha256": digests})
        if self.writer is not None:
            self.writer.close()
        return TrainResult(self.epoch - start_epoch, self.best, stopped, self.out)

    def close(self) -> None:
        """Destroy the process group if this trainer created it (so a ``torchrun`` job exits cleanly)."""
        if self.owns_process_group and torch.distributed.is_initialized():
            torch.distributed.destroy_process_group()
        self.owns_process_group = False

    def _draw_validation_images(self) -> None:
        n = min(self.cfg.log.images, len(self.val_ds))
        if n == 0:
            return
        from ..decode import decode, size_scale_matrix
        from .visualize import draw_prediction_vs_truth

        model = self.eval_model
        model.eval()  # rank 0 alone draws: the unwrapped model, a DDP forward would wait for the other ranks
        with torch.no_grad():
            images, targets, _ = collate([self.val_ds[i] for i in range(n)])
            out = model(images.to(self.device).to(memory_format=self.memory_format))
            dets = decode({k: v.float() for k, v in out.items()}, targets["P"], torch.eye(3).expand(n, 3, 3),
                          K=self.cfg.eval.K, score_threshold=self.cfg.eval.score_threshold,
                          one_class_per_peak=self.cfg.eval.one_class_per_peak, placement=self.cfg.eval.placement,
                          size_scale=size_scale_matrix(self.cfg.eval.size_scale), size_anchor=self.cfg.eval.size_anchor)
        self.model.train()
        for i in range(n):
            picture = draw_prediction_vs_truth(images[i], targets, i, dets[i], self.cfg.data.input_size)
            self.writer.add_image(f"val/{i}", picture, self.epoch, dataformats="HWC")


def train(cfg: TrainConfig, out_dir, resume: bool = False, init_from=None, progress: bool = True) -> TrainResult:
    """Train ``cfg`` into ``out_dir`` (``resume``: continue from its ``last.pt``); under ``torchrun``, the process
    group the trainer created is destroyed at the end, also on an error."""
    trainer = Trainer(cfg, out_dir, init_from=init_from, progress=progress)
    try:
        if resume:
            trainer.resume()
        return trainer.run()
    finally:
        trainer.close()
