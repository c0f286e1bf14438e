"""The planner's per-push elementwise work on a CPU, fused into one pass each (numba): PyTorch runs every
elementwise op as its own pass over memory. At bfloat16 those passes cost more than the convolutions;
at float32 they were 42 % of a vines CEM step (torch.profiler, AMD EPYC, AVX2).

Tensors are channels_last, (B, H, W, C) flat per push: float32 as they are, bfloat16 as their raw 16-bit
patterns (uint16). Arithmetic is in float32; bfloat16 results are rounded to nearest even, as PyTorch
rounds them. Each kernel is compiled once per element type.
"""

from __future__ import annotations

import numba
import numpy as np
import torch
from llvmlite import ir
from numba import njit, prange
from numba.core import types
from numba.extending import intrinsic, overload


@intrinsic
def _float_of_bits(typingctx, bits):
    """The float32 whose bit pattern is ``bits`` (uint32): a register reinterpretation, no memory."""

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.FloatType())

    return types.float32(types.uint32), codegen


@intrinsic
def _bits_of_float(typingctx, value):
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(32))

    return types.uint32(types.float32), codegen


@njit(inline="always")
def _bf16_to_float(bits):
    """bfloat16 bit pattern (uint16) -> float32."""
    return _float_of_bits(np.uint32(bits) << np.uint32(16))


@njit(inline="always")
def _float_to_bf16(value):
    """float32 -> bfloat16 bit pattern, rounded to nearest even."""
    u = _bits_of_float(value)
    return np.uint16((u + np.uint32(0x7FFF) + ((u >> np.uint32(16)) & np.uint32(1))) >> np.uint32(16))


def _wide(stored):
    """A stored element (float32, or a bfloat16 bit pattern) as float32."""


def _narrow(value, like):
    """float32 ``value`` as an element of ``like``'s type (the output array's)."""


@overload(_wide, inline="always")
def _wide_for(stored):
    if isinstance(stored, types.Float):
        return lambda stored: stored
    return lambda stored: _bf16_to_float(stored)


@overload(_narrow, inline="always")
def _narrow_for(value, like):
    if isinstance(like.dtype, types.Float):
        return lambda value, like: value
    return lambda value, like: _float_to_bf16(value)


# The up-path arrives in phase form (see ``planning_net.phase_kernel``): y[b, m, n, (2 r + s) * C + c] is
# channel c of output pixel (2 m + r, 2 n + s), so output row 2 m + r is, for each n, the 2 C contiguous
# values at y[b, m, n, 2 r C : 2 (r + 1) C]. Arrays are flat per push, (B, H * W * C), and indices unsigned:
# numba then drops its negative-index checks and the inner loops vectorise.

_1, _2, _4 = np.uint64(1), np.uint64(2), np.uint64(4)


@njit(parallel=True, fastmath=True, cache=True)
def _add_relu(y, phase_side, crop_maps, crop_of, bias_map, size, channels, out):
    c, side, cols = np.uint64(channels), np.uint64(size), np.uint64(phase_side)
    for b in prange(y.shape[0]):
        phased, source, target = y[b], crop_maps[crop_of[b]], out[b]
        for i in range(side):
            src_row, dst_row = (i >> _1) * cols * _4 * c + (i & _1) * _2 * c, i * side * c
            for n in range(cols):
                src, dst = src_row + n * _4 * c, dst_row + n * _2 * c
                for k in range(min(_2 * c, (side - _2 * n) * c)):  # an odd size's last column has one pixel
                    v = _wide(phased[src + k]) + _wide(source[dst + k]) + _wide(bias_map[dst + k])
                    target[dst + k] = _narrow(max(v, np.float32(0.0)), target)


@njit(parallel=True, fastmath=True, cache=True)
def _count(
    y,
    phase_side,
    crop_maps,
    crop_of,
    bias_map,
    size,
    channels,
    head,
    head_bias,
    rows,
    row_weights,
    cols,
    col_weights,
    counted,
    margin,
    expected,
    out,
):
    c, side, phase_cols = np.uint64(channels), np.uint64(size), np.uint64(phase_side)
    for b in prange(y.shape[0]):
        phased, source = y[b], crop_maps[crop_of[b]]
        logit = np.empty((size, size), np.float32)
        for i in range(side):
            src_row = (i >> _1) * phase_cols * _4 * c + (i & _1) * _2 * c
            for j in range(side):
                src, dst = src_row + (j >> _1) * _4 * c + (j & _1) * c, (i * side + j) * c
                acc = np.float32(head_bias)
                for k in range(c):
                    v = _wide(phased[src + k]) + _wide(source[dst + k]) + _wide(bias_map[dst + k])
                    acc += head[k] * max(v, np.float32(0.0))
                logit[i, j] = acc
        # bilinear resize (PyTorch's align_corners=False source coordinates), threshold, count: columns
        # first (a gather over the small map), then rows (contiguous)
        wide = np.empty((size, cols.shape[0]), np.float32)
        for i in range(size):
            for k in range(cols.shape[0]):
                wc = col_weights[k]
                wide[i, k] = (np.float32(1.0) - wc) * logit[i, cols[k, 0]] + wc * logit[i, cols[k, 1]]
        total = np.float32(0.0)
        for r in range(rows.shape[0]):
            upper, lower, wr = wide[rows[r, 0]], wide[rows[r, 1]], row_weights[r]
            mask = counted[b, r]
            if expected:  # the sum of the probabilities
                for k in range(cols.shape[0]):
                    v = (np.float32(1.0) - wr) * upper[k] + wr * lower[k]
                    total += mask[k] / (np.float32(1.0) + np.exp(-v))
            else:
                hits = 0
                for k in range(cols.shape[0]):
                    hits += ((np.float32(1.0) - wr) * upper[k] + wr * lower[k] >= margin) & mask[k]
                total += np.float32(hits)
        out[b] = total


FUSED_DTYPES = (torch.float32, torch.bfloat16)


def _flat(x: torch.Tensor) -> np.ndarray:
    """(B, C, H, W) channels_last CPU tensor -> (B, H * W * C) without a copy: float32 as it is, bfloat16 as
    its uint16 bit patterns."""
    nhwc = x.permute(0, 2, 3, 1)
    if x.dtype not in FUSED_DTYPES or x.device.type != "cpu" or not nhwc.is_contiguous():
        raise ValueError(
            f"Expected a float32 or bfloat16 channels_last CPU tensor, got {x.dtype} {x.device} {x.stride()}"
        )
    if x.dtype == torch.float32:
        return nhwc.numpy().reshape(len(x), -1)
    return nhwc.view(torch.int16).numpy().view(np.uint16).reshape(len(x), -1)


def resize_taps(size_in: int, size_out: int) -> tuple[np.ndarray, np.ndarray]:
    """Source indices (size_out, 2) and weights of the second one, as ``F.interpolate(mode="bilinear",
    align_corners=False)`` computes them."""
    src = np.maximum((np.arange(size_out) + 0.5) * (size_in / size_out) - 0.5, 0.0)
    low = np.minimum(np.floor(src).astype(np.int64), size_in - 1)
    high = np.minimum(low + 1, size_in - 1)
    return np.stack([low, high], 1), (src - low).astype(np.float32)


def _threads() -> None:
    """As many threads as torch uses. The threading layer is chosen at the first call: OpenMP where torch
    runs several threads (measured fastest here), numba's own work queue where it runs one, as in
    ``ppg-benchmark``'s workers: OpenMP's idle threads spin, and two single-threaded workers then slowed
    each other from 0.35 to 1-5 s a planning step."""
    if not numba.config.THREADING_LAYER or numba.config.THREADING_LAYER == "default":
        numba.config.THREADING_LAYER = "omp" if torch.get_num_threads() > 1 else "workqueue"
    numba.set_num_threads(max(1, min(torch.get_num_threads(), numba.config.NUMBA_NUM_THREADS)))


def add_relu(
    y: torch.Tensor, crop_maps: torch.Tensor, crop_of: torch.Tensor, bias_map: torch.Tensor, size: int
) -> torch.Tensor:
    """relu(shuffled(y) + crop_maps[crop_of] + bias_map), (B, C, size, size) channels_last: ``y`` is the
    up-path in phase form (B, 4 C, m, m), ``bias_map`` (1, C, size, size); CPU tensors of one of
    ``FUSED_DTYPES``."""
    _threads()
    channels = crop_maps.shape[1]
    out = torch.empty(len(y), channels, size, size, dtype=y.dtype, memory_format=torch.channels_last)
    _add_relu(_flat(y), y.shape[-1], _flat(crop_maps), crop_of.numpy(), _flat(bias_map)[0], size, channels, _flat(out))
    return out


def count_revealed(
    y: torch.Tensor,
    crop_maps: torch.Tensor,
    crop_of: torch.Tensor,
    bias_map: torch.Tensor,
    head: torch.Tensor,
    head_bias: float,
    counted: torch.Tensor,
    margin: float | None,
) -> torch.Tensor:
    """(B,) float32: pixels of ``counted`` (B, S, S) where the head's logit margin over relu(shuffled(y) +
    crop_maps[crop_of] + bias_map), resized to S x S, is >= ``margin``; with ``margin=None`` the sum of
    their probabilities (the expected revealed pixels); as for ``add_relu``."""
    _threads()
    size = crop_maps.shape[-1]
    rows, row_weights = resize_taps(size, counted.shape[-2])
    cols, col_weights = resize_taps(size, counted.shape[-1])
    out = np.empty(len(y), np.float32)
    _count(
        _flat(y),
        y.shape[-1],
        _flat(crop_maps),
        crop_of.numpy(),
        _flat(bias_map)[0],
        size,
        crop_maps.shape[1],
        head.float().numpy(),
        np.float32(head_bias),
        rows,
        row_weights,
        cols,
        col_weights,
        counted.numpy(),
        np.float32(0.0 if margin is None else margin),
        margin is None,
        out,
    )
    return torch.from_numpy(out)
