"""One optimizer step of the MCN: the loss of a merged batch (binary cross-entropy, or the naive
classifier's cross-entropy) and the module DistributedDataParallel wraps.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from drivelog.train.batches import MergedBatch

if TYPE_CHECKING:
    import torch

    from drivelog.model.mcn import MCN


def device_tensor(array: np.ndarray, device: str) -> torch.Tensor:
    import torch

    array = np.ascontiguousarray(array)
    if not array.flags.writeable:  # a read-only memory map: torch wants its own copy
        array = array.copy()
    return torch.from_numpy(array).to(device)


def train_step(
    model: MCN,
    optimizer: torch.optim.Optimizer,
    merged: MergedBatch,
    *,
    device: str,
    bf16: bool,
    positive_weight: float = 1.0,
    wrapped: Any = None,
) -> float:
    """One optimizer step on a merged batch; returns the loss (positives weighted by
    ``positive_weight``). ``wrapped``: ``model``'s `StepLoss` in DistributedDataParallel, whose
    backward all-reduces the gradients (None: one process)."""
    import torch

    frames = device_tensor(merged.frames, device)
    with torch.autocast(device, dtype=torch.bfloat16, enabled=bf16):
        if wrapped is not None:  # DistributedDataParallel over a `StepLoss` of ``model``
            loss = wrapped(frames, merged, device=device, positive_weight=positive_weight)
        else:
            loss = step_loss(model, frames, merged, device=device, positive_weight=positive_weight)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return float(loss.detach())


def step_loss(
    model: MCN, frames: torch.Tensor, merged: MergedBatch, *, device: str, positive_weight: float
) -> torch.Tensor:
    """The training loss of one merged batch (``frames``: its frames as a tensor)."""
    import torch
    import torch.nn.functional as nnf

    if model.classifier is not None:
        logits = model.classify(frames[device_tensor(merged.class_rows, device)])
        return nnf.cross_entropy(logits.float(), device_tensor(merged.class_ids, device))
    logits = model.forward_batch(
        frames, device_tensor(merged.ref_index, device), device_tensor(merged.test_index, device)
    )
    weight = None
    if positive_weight != 1.0:
        weight = torch.tensor(positive_weight, dtype=torch.float32, device=device)
    return nnf.binary_cross_entropy_with_logits(
        logits.float(), device_tensor(merged.label, device), pos_weight=weight
    )


def step_module(model: MCN) -> torch.nn.Module:
    """``model``'s `step_loss` as a module's ``forward``: what DistributedDataParallel wraps
    (it syncs gradients of what runs through its ``forward``; the MCN trains through
    ``forward_batch`` / ``classify``)."""
    import torch

    class StepLoss(torch.nn.Module):
        def __init__(self, inner: MCN) -> None:
            super().__init__()
            self.model = inner

        def forward(
            self, frames: torch.Tensor, merged: MergedBatch, *, device: str, positive_weight: float
        ) -> torch.Tensor:
            return step_loss(
                self.model, frames, merged, device=device, positive_weight=positive_weight
            )

    return StepLoss(model)
