"""Streaming section-end detection: the vehicle's loop, one camera frame at a time (docs/spec.md
§7).

``StreamingDetector(scorer_or_model)`` keeps the current section's reference embeddings (computed
once, by `set_reference`) and a ring buffer of the last 10 live embeddings. Each `push(frame)` runs
the extractor on that ONE frame, then the memory layer and the differentiator on (reference, last
10): the work per frame is one image, not 20. Until 10 frames have been pushed it returns None.

Changing the reference (the next queue entry) keeps the live buffer: the last 10 frames are still
the last 10 frames. `reset()` empties it (a new drive).

For an `MCN` (or the scorer of a checkpoint, `drivelog.model.mcn_scorer.load_scorer`) the fast path
runs in torch: inference mode and channels-last convolutions (`bench/stream.py`: well above 300
frames/s on one thread). ``trace=True`` also traces and freezes the extractor with TorchScript,
which torch 2.13 deprecates: off by default. Any other `WindowScorer` (SeqSLAM) streams through
its numpy ``embed`` / ``score``.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from drivelog.errors import TrainError

if TYPE_CHECKING:
    import torch

    from drivelog.model.detector import WindowScorer
    from drivelog.model.mcn import MCN


class StreamingDetector:
    """Per-frame probabilities that the live window is the end of the reference's section."""

    def __init__(
        self, scorer_or_model: Any, *, channels_last: bool = True, trace: bool = False
    ) -> None:
        from drivelog.model.mcn import MCN

        model = getattr(scorer_or_model, "model", scorer_or_model)
        self._model: MCN | None = model if isinstance(model, MCN) else None
        self._scorer: WindowScorer | None = None if self._model is not None else scorer_or_model
        if self._model is None and not (
            hasattr(scorer_or_model, "embed") and hasattr(scorer_or_model, "score")
        ):
            raise TrainError(
                f"StreamingDetector needs an MCN or a WindowScorer, got "
                f"{type(scorer_or_model).__name__}"
            )
        source = self._model.config if self._model is not None else None
        self.window: int = source.window if source is not None else int(scorer_or_model.window)
        self.name: str = source.name if source is not None else str(scorer_or_model.name)
        self._trace = trace
        self._channels_last = channels_last
        self._extract: Any = None  # the (traced) frame -> embedding function of the fast path
        self._reference: Any = None  # [1, T, E]
        self._live: Any = None  # ring buffer [T, E]
        self._count = 0  # frames pushed since the last reset
        self._orders: Any = None  # [T, T]: the ring buffer's slots in time order, per start slot
        if self._model is not None:
            self._prepare_model(self._model)

    # --- public --------------------------------------------------------------------------------
    @property
    def frames_seen(self) -> int:
        return self._count

    def reset(self) -> None:
        """Forget the live frames (the reference stays)."""
        self._count = 0
        self._live = None

    def set_reference(self, frames: np.ndarray) -> None:
        """The current queue entry: uint8 ``[T, C, H, W]`` (its section's last T frames)."""
        frames = np.asarray(frames)
        if frames.ndim != 4 or frames.shape[0] != self.window:
            raise TrainError(
                f"{self.name}: a reference is {self.window} frames [T, C, H, W], got shape "
                f"{tuple(frames.shape)}"
            )
        if self._model is not None:
            import torch

            with torch.inference_mode():
                self._reference = self._embed_torch(frames).unsqueeze(0)
        else:
            assert self._scorer is not None
            self._reference = np.asarray(self._scorer.embed(frames), dtype=np.float32)[None]

    def push(self, frame: np.ndarray) -> float | None:
        """One live uint8 ``[C, H, W]`` frame -> p in [0, 1] once T frames are in, else None."""
        if self._reference is None:
            raise TrainError(f"{self.name}: set_reference() before pushing live frames")
        frame = np.asarray(frame)
        if frame.ndim != 3:
            raise TrainError(
                f"{self.name}: a live frame is [C, H, W], got shape {tuple(frame.shape)}"
            )
        if self._model is not None:
            return self._push_torch(frame)
        return self._push_numpy(frame)

    # --- the torch fast path -------------------------------------------------------------------
    def _prepare_model(self, model: MCN) -> None:
        import torch

        model.eval()
        if model.config.extractor in ("conv2d", "conv3d"):
            model.use_channels_last(self._channels_last)
        self._extract = model.embed
        if self._trace and model.config.extractor == "conv2d":
            config = model.config
            example = torch.zeros(1, config.channels, config.height, config.width)
            layout = torch.channels_last if self._channels_last else torch.contiguous_format
            example = example.to(model.device).contiguous(memory_format=layout)
            with torch.inference_mode(), warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)  # torch 2.13 deprecates jit
                module = torch.jit.trace(model.extractor, example)  # type: ignore[no-untyped-call]
                traced = torch.jit.freeze(module.eval())

            def extract(frames: torch.Tensor) -> torch.Tensor:
                x = frames.to(model.device).to(torch.float32).mul_(1.0 / 255.0)
                out: torch.Tensor = traced(x.contiguous(memory_format=layout))
                return out

            self._extract = extract

    def _embed_torch(self, frames: np.ndarray) -> torch.Tensor:
        import torch

        array = np.ascontiguousarray(frames)
        tensor = torch.from_numpy(array if array.flags.writeable else array.copy())
        if tensor.dtype != torch.uint8:
            raise TrainError(f"{self.name}: frames must be uint8 pixels, got {tensor.dtype}")
        out: torch.Tensor = self._extract(tensor).float()
        return out

    def _push_torch(self, frame: np.ndarray) -> float | None:
        import torch

        assert self._model is not None
        with torch.inference_mode():
            embedding = self._embed_torch(frame[None])[0]
            if self._live is None:
                self._live = torch.empty(
                    (self.window, embedding.shape[0]), dtype=embedding.dtype
                ).to(embedding.device)
            self._live[self._count % self.window] = embedding
            self._count += 1
            if self._count < self.window:
                return None
            if self._orders is None:
                steps = torch.arange(self.window)
                orders = (steps[None] + steps[:, None]) % self.window  # row k starts at slot k
                self._orders = orders.to(self._live.device)
            window = self._live[self._orders[self._count % self.window]].unsqueeze(0)
            return float(self._model.probabilities(self._reference, window)[0])

    # --- any WindowScorer ----------------------------------------------------------------------
    def _push_numpy(self, frame: np.ndarray) -> float | None:
        assert self._scorer is not None
        embedding = np.asarray(self._scorer.embed(frame[None]), dtype=np.float32)[0]
        if self._live is None:
            self._live = np.empty((self.window, embedding.shape[0]), dtype=np.float32)
        self._live[self._count % self.window] = embedding
        self._count += 1
        if self._count < self.window:
            return None
        start = self._count % self.window
        window = np.roll(self._live, -start, axis=0)[None]
        return float(self._scorer.score(self._reference, window)[0])
