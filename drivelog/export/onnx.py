"""`drivelog export onnx`: a trained detector and task networks as ONNX graphs for the vehicle.

The graphs follow the split of the Navigator's streaming loop (`drivelog.evaluate.stream`): the
per-frame extractor runs once per camera frame (and once per frame of a memory entry), the
per-window head compares the entry's T reference embeddings with the last T live ones, and one
steering graph per task steers the frame (only the active task's graph runs). The folder's layout
is `drivelog.contracts.vehicle`; `drivelog.runtime` drives it with onnxruntime alone.

After writing the graphs the export runs them with onnxruntime on seeded frames and windows and
compares with torch on the same inputs: the largest differences go into the manifest, and an
export that differs by more than ``rtol * |torch| + atol`` is refused (`ExportError`).
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drivelog import __version__
from drivelog.contracts import vehicle as v
from drivelog.errors import DrivelogError, ExportError
from drivelog.io.atomic import atomic_path

if TYPE_CHECKING:
    import torch
    from torch import nn

    from drivelog.model.mcn import MCN
    from drivelog.navigate.steer_model import SteerNet


@dataclass(frozen=True, slots=True)
class OnnxExportConfig:
    """Options of `drivelog export onnx` (one field a flag)."""

    opset: int = 17  # ONNX opset of the graphs (onnxruntime >= 1.14 runs 17)
    check_frames: int = 16  # seeded random frames the onnxruntime-vs-torch check runs
    rtol: float = 1e-4  # the check's tolerance: |onnx - torch| <= rtol * |torch| + atol
    atol: float = 1e-5
    seed: int = 0  # of the check's frames

    def __post_init__(self) -> None:
        if not 13 <= self.opset <= 21:
            raise ExportError(f"opset must lie in 13..21, got {self.opset}")
        if self.check_frames < 1:
            raise ExportError(f"check_frames must be >= 1, got {self.check_frames}")
        if self.rtol < 0 or self.atol < 0:
            raise ExportError(f"rtol and atol must be >= 0, got {self.rtol}, {self.atol}")


@dataclass(frozen=True, slots=True)
class OnnxExportResult:
    out_dir: Path
    manifest: dict[str, Any]


def _modules() -> tuple[type[nn.Module], type[nn.Module], type[nn.Module]]:
    """The export wrappers (built lazily: torch is imported only when exporting)."""
    import torch
    from torch import nn

    from drivelog.model.mcn import scale_frames

    class Extractor(nn.Module):
        def __init__(self, members: list[MCN]) -> None:
            super().__init__()
            self.members = nn.ModuleList(members)
            self.plain = list(members)

        def forward(self, frames: torch.Tensor) -> torch.Tensor:
            return torch.cat([m.embed(frames).float() for m in self.plain], dim=-1)

    class Head(nn.Module):
        def __init__(self, members: list[MCN]) -> None:
            super().__init__()
            self.members = nn.ModuleList(members)
            self.plain = list(members)
            self.widths = [m.config.frame_features for m in members]

        def forward(self, reference: torch.Tensor, window: torch.Tensor) -> torch.Tensor:
            total = reference.new_zeros(reference.shape[0])
            start = 0
            for member, width in zip(self.plain, self.widths, strict=True):
                part = slice(start, start + width)
                total = total + member.probabilities(reference[:, :, part], window[:, :, part])
                start += width
            return total / len(self.widths)

    class TaskSteer(nn.Module):
        def __init__(self, steer: SteerNet, task: int) -> None:
            super().__init__()
            self.steer = steer
            self.task = task

        def forward(self, frames: torch.Tensor) -> torch.Tensor:
            x = scale_frames(frames)
            if self.steer.config.arch == "conditioned":
                tasks = torch.full((x.shape[0],), self.task, dtype=torch.int64)
                out = self.steer._conditioned(x, tasks)
            else:
                out = self.steer.networks[self.task](x)
            return out.clamp(-1.0, 1.0)

    return Extractor, Head, TaskSteer


def _export(module: nn.Module, args: tuple[Any, ...], path: Path, **names: Any) -> None:
    import torch

    module.eval()  # the exporter restores the wrapper's mode afterwards: it must be eval too
    with warnings.catch_warnings():
        # the TorchScript-based exporter (no onnxscript needed) is deprecated in torch 2.9+;
        # constant folding and LSTM batch notes are informational
        warnings.simplefilter("ignore")
        torch.onnx.export(module, args, str(path), dynamo=False, do_constant_folding=True, **names)


def _session(path: Path) -> Any:
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def _load_detector(model: Path) -> tuple[list[MCN], list[Path]]:
    from drivelog.model.checkpoint import load_checkpoint, restore_model
    from drivelog.model.ensemble import ensemble_members, is_ensemble_file

    sources = ensemble_members(model) if is_ensemble_file(model) else [model]
    members = [restore_model(load_checkpoint(p)).eval() for p in sources]
    first = members[0].config
    shape = (first.channels, first.height, first.width, first.window)
    for member, source in zip(members, sources, strict=True):
        c = member.config
        if (c.channels, c.height, c.width, c.window) != shape:
            raise ExportError(
                f"{source}: reads other frames or windows than {sources[0]}; an ensemble's "
                f"members must share frame size and window"
            )
    return members, sources


def _save_weights(path: Path, modules: dict[str, nn.Module], metadata: dict[str, str]) -> None:
    from safetensors.torch import save_file

    tensors = {
        f"{prefix}{name}": t.detach().cpu().contiguous().clone()
        for prefix, module in modules.items()
        for name, t in module.state_dict().items()
    }
    save_file(tensors, str(path), metadata=metadata)


def _check(name: str, got: np.ndarray, want: np.ndarray, config: OnnxExportConfig) -> float:
    diff = float(np.max(np.abs(got.astype(np.float64) - want.astype(np.float64)), initial=0.0))
    if not np.allclose(got, want, rtol=config.rtol, atol=config.atol):
        raise ExportError(
            f"onnxruntime's {name} differ from torch's by up to {diff:.3g} (more than rtol "
            f"{config.rtol} / atol {config.atol}); report this model config, or pass a larger "
            f"--rtol/--atol if that difference is acceptable"
        )
    return diff


def export_onnx(
    model: Path,
    out_dir: Path,
    *,
    steer: Path | None = None,
    config: OnnxExportConfig | None = None,
) -> OnnxExportResult:
    """Export ``model`` (``best.pt`` or ``ensemble.json``) and the task networks of ``steer``
    (a `drivelog train steer` checkpoint) into the folder ``out_dir`` (replaced when complete)."""
    import torch

    from drivelog.navigate.config import TASKS

    config = config or OnnxExportConfig()
    model, out_dir = Path(model), Path(out_dir)
    try:
        members, sources = _load_detector(model)
    except ExportError:
        raise
    except DrivelogError as err:
        raise ExportError(f"MODEL: {err}") from err
    steer_net = None
    if steer is not None:
        from drivelog.navigate.steer_checkpoint import load_steer_model

        try:
            steer_net = load_steer_model(Path(steer)).eval()
        except DrivelogError as err:
            raise ExportError(f"--steer: {err}") from err
    first = members[0].config
    frame_shape = (first.channels, first.height, first.width)
    window = first.window
    if steer_net is not None and steer_net.config.frame_shape != frame_shape:
        raise ExportError(
            f"{steer}: the task networks take frames {steer_net.config.frame_shape} but the "
            f"detector {model} takes {frame_shape} (CxHxW); train both on one dataset"
        )
    Extractor, Head, TaskSteer = _modules()
    extractor, head = Extractor(members).eval(), Head(members).eval()
    embedding = sum(m.config.frame_features for m in members)
    rng = np.random.default_rng(config.seed)
    frames = rng.integers(0, 256, (config.check_frames, *frame_shape), dtype=np.uint8)

    with atomic_path(out_dir) as tmp:
        tmp.mkdir(parents=True)
        frames_t = torch.from_numpy(frames)
        _export(
            extractor, (frames_t[:1],), tmp / v.EXTRACTOR_NAME,
            input_names=[v.FRAMES_INPUT], output_names=[v.EMBEDDINGS_OUTPUT],
            dynamic_axes={v.FRAMES_INPUT: {0: "n"}, v.EMBEDDINGS_OUTPUT: {0: "n"}},
            opset_version=config.opset,
        )  # fmt: skip
        reference_t = torch.zeros(1, window, embedding)
        _export(
            head, (reference_t, reference_t), tmp / v.HEAD_NAME,
            input_names=[v.REFERENCE_INPUT, v.WINDOW_INPUT],
            output_names=[v.PROBABILITY_OUTPUT],
            dynamic_axes={v.REFERENCE_INPUT: {0: "b"}, v.WINDOW_INPUT: {0: "b"},
                          v.PROBABILITY_OUTPUT: {0: "b"}},
            opset_version=config.opset,
        )  # fmt: skip
        with torch.inference_mode():
            want_embeddings = extractor(frames_t).numpy()
        got_embeddings = _session(tmp / v.EXTRACTOR_NAME).run(None, {v.FRAMES_INPUT: frames})[0]
        embed_diff = _check("embeddings", got_embeddings, want_embeddings, config)
        # windows: every frame's window of T embeddings against a shuffled copy as reference
        rows = (np.arange(window)[None] + np.arange(config.check_frames)[:, None]) % len(frames)
        windows = want_embeddings[rows].astype(np.float32)
        references = windows[rng.permutation(len(windows))]
        references[0] = windows[0]  # one identical pair (the end of a section looks like this)
        with torch.inference_mode():
            want_p = head(torch.from_numpy(references), torch.from_numpy(windows)).numpy()
        got_p = _session(tmp / v.HEAD_NAME).run(
            None, {v.REFERENCE_INPUT: references, v.WINDOW_INPUT: windows}
        )[0]
        p_diff = _check("probabilities", got_p, want_p, config)

        # one key: safetensors writes a metadata dict in hash order (two keys differ run to run)
        metadata = {
            "drivelog": json.dumps(
                {"format": v.VEHICLE_FORMAT, "drivelog_version": __version__}, sort_keys=True
            )
        }
        _save_weights(
            tmp / v.DETECTOR_WEIGHTS_NAME,
            {(f"member-{k}." if len(members) > 1 else ""): m for k, m in enumerate(members)},
            metadata,
        )
        detector_configs = [m.config.to_dict() for m in members]
        (tmp / v.DETECTOR_CONFIG_NAME).write_text(
            json.dumps(
                detector_configs[0] if len(members) == 1 else {"members": detector_configs},
                indent=2,
                sort_keys=True,
            )
            + "\n"
        )
        steer_record: v.SteerRecord | None = None
        steer_diff: float | None = None
        if steer_net is not None:
            assert steer is not None
            files: dict[str, str] = {}
            steer_diff = 0.0
            for k, task in enumerate(TASKS):
                name = v.steer_file_name(str(task))
                task_module = TaskSteer(steer_net, k).eval()
                _export(
                    task_module, (frames_t[:1],), tmp / name,
                    input_names=[v.FRAMES_INPUT], output_names=[v.STEERING_OUTPUT],
                    dynamic_axes={v.FRAMES_INPUT: {0: "n"}, v.STEERING_OUTPUT: {0: "n"}},
                    opset_version=config.opset,
                )  # fmt: skip
                with torch.inference_mode():
                    want_s = task_module(frames_t).numpy()
                got_s = _session(tmp / name).run(None, {v.FRAMES_INPUT: frames})[0]
                steer_diff = max(steer_diff, _check(f"{task} steering", got_s, want_s, config))
                files[str(task)] = name
            _save_weights(tmp / v.STEER_WEIGHTS_NAME, {"": steer_net}, metadata)
            (tmp / v.STEER_CONFIG_NAME).write_text(
                json.dumps(steer_net.config.to_dict(), indent=2, sort_keys=True) + "\n"
            )
            steer_record = {"name": steer_net.config.name, "source": str(steer), "tasks": files}
        names = {m.config.name for m in members}
        inner = names.pop() if len(names) == 1 else "mixed"
        manifest: v.Manifest = {
            "format": v.VEHICLE_FORMAT,
            "format_version": v.VEHICLE_FORMAT_VERSION,
            "drivelog_version": __version__,
            "opset": config.opset,
            "frame_shape": list(frame_shape),
            "window": window,
            "detector": {
                "name": inner if len(members) == 1 else f"ensemble({len(members)}x {inner})",
                "sources": [str(p) for p in sources],
                "embedding": embedding,
                "extractor": v.EXTRACTOR_NAME,
                "head": v.HEAD_NAME,
            },
            "steer": steer_record,
            "check": {
                "frames": config.check_frames,
                "embeddings_max_abs_diff": embed_diff,
                "probability_max_abs_diff": p_diff,
                "steering_max_abs_diff": steer_diff,
                "rtol": config.rtol,
                "atol": config.atol,
            },
        }
        data = {**manifest, "export_config": dataclasses.asdict(config)}
        (tmp / v.MANIFEST_NAME).write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    return OnnxExportResult(out_dir, data)
