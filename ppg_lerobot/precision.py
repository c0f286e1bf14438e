"""Which float type SRPNet computes in, decided on the machine that runs it (never stored resolved)."""

from __future__ import annotations

import functools

import torch

PRECISIONS = {"bfloat16": torch.bfloat16, "float32": torch.float32}
AUTO = "auto"


@functools.cache
def bf16_is_fast(device: torch.device | str) -> bool:
    """Whether bfloat16 convolutions run natively here (AVX-512 BF16 / AMX on a CPU, any CUDA GPU with
    bf16): what the planner's and the trainer's "auto" precision picks."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    if device.type == "cpu":
        return bool(torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported())
    return False


def check_precision(precision: str) -> None:
    if precision != AUTO and precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {[AUTO, *PRECISIONS]}, got {precision!r}")


def resolve_precision(precision: str, device: torch.device | str | None) -> torch.dtype:
    """``auto`` -> bfloat16 where ``device`` runs it natively, else float32; a named precision as is."""
    check_precision(precision)
    if precision == AUTO:
        return torch.bfloat16 if bf16_is_fast(device or "cpu") else torch.float32
    return PRECISIONS[precision]


def precision_name(dtype: torch.dtype) -> str:
    return {value: name for name, value in PRECISIONS.items()}[dtype]
