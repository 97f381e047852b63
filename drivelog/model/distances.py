"""The memory layer: distances between a reference and a test window of embeddings (docs/spec.md
§6).

Pure tensor functions. A *paired* distance compares test step t with reference step t; its
*cross* form compares test step t with every reference step s (a T x T matrix, "similar to a
covariance matrix" in the paper). The differentiator reads the result as a sequence over the test
steps t: for ``l1cross+l2cross`` row t holds the 10 L1 then the 10 L2 distances (20 features).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
import torch.nn.functional as nnf

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

L2_EPS = 1e-8  # inside the square root: keeps the gradient finite for identical embeddings


def _diff(ref: torch.Tensor, test: torch.Tensor) -> torch.Tensor:
    return test - ref


def _absdiff(ref: torch.Tensor, test: torch.Tensor) -> torch.Tensor:
    return (test - ref).abs()


def _sqdiff(ref: torch.Tensor, test: torch.Tensor) -> torch.Tensor:
    return (test - ref).square()


def _l1(ref: torch.Tensor, test: torch.Tensor) -> torch.Tensor:
    return (test - ref).abs().sum(dim=-1, keepdim=True)


def _l2(ref: torch.Tensor, test: torch.Tensor) -> torch.Tensor:
    return ((test - ref).square().sum(dim=-1, keepdim=True) + L2_EPS).sqrt()


def _cossim(ref: torch.Tensor, test: torch.Tensor) -> torch.Tensor:
    return nnf.cosine_similarity(test, ref, dim=-1, eps=1e-8).unsqueeze(-1)


DISTANCE_FUNCTIONS: dict[str, Callable[[torch.Tensor, torch.Tensor], torch.Tensor]] = {
    "diff": _diff,
    "absdiff": _absdiff,
    "sqdiff": _sqdiff,
    "l1": _l1,
    "l2": _l2,
    "cossim": _cossim,
}


def distance(ref: torch.Tensor, test: torch.Tensor, name: str, *, cross: bool) -> torch.Tensor:
    """One distance of ``[B, T, E]`` windows -> ``[B, T, k]`` (paired) or ``[B, T, T*k]`` (cross),
    where k = E for the vector distances (diff, absdiff, sqdiff) and 1 for l1, l2, cossim.

    In the cross form, feature ``s*k + j`` of test step ``t`` compares test step t with reference
    step s.
    """
    function = DISTANCE_FUNCTIONS[name]
    if not cross:
        return function(ref, test)
    B, T = test.shape[:2]
    pairs = function(ref.unsqueeze(1), test.unsqueeze(2))  # [B, T_test, T_ref, k]
    return pairs.reshape(B, T, -1)


def memory_layer(
    ref: torch.Tensor, test: torch.Tensor, terms: Sequence[tuple[str, bool]]
) -> torch.Tensor:
    """The memory layer: the listed (distance, cross) terms concatenated per test step.

    No terms (remMEM) concatenates the two embeddings of each step: ``[B, T, 2E]``.
    """
    if not terms:
        return torch.cat([ref, test], dim=-1)
    return torch.cat([distance(ref, test, name, cross=cross) for name, cross in terms], dim=-1)
