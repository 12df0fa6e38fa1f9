"""The scan block's convolution stack as one fused CPU kernel (numba) for inference: the collector's policy calls.

The stack (SPEC §7.1: Conv1d 'valid' stride 1, each followed by a leaky ReLU, and MaxPool1d with stride = kernel)
has 1-8 channels. PyTorch runs it as ~14 oneDNN / ATen calls per forward, each with a fixed cost of tens of
microseconds, which at the collector's batches (2 scans per sim, 16-128 scans) is most of the time. Here one call
walks the batch scan by scan: the ~4,400 activations of one scan (17 KB) stay in L1 while every layer runs on them.
Same parameters, same arithmetic in fp32 (tests/agent/test_scan_kernel.py checks it against the Conv1d stack);
`experiments/bench/scan_block.py` measures both.

Only the forward: with autograd the learner keeps PyTorch's kernels. A backward written the same way (recomputing
each scan's forward, parameter gradients accumulated per scan) was measured slower than oneDNN's at the learner's
minibatch (a first version, one tap per pass: 28 vs 15 ms of forward + backward for 1,024 scans, one thread), so it
was not kept.

Layout: the layers are described by an int64 table (one row per layer: kind, c_in, l_in, c_out, l_out, k, weight
offset, bias offset, activation offset in, activation offset out), all weights and biases by one flat fp32 vector,
and a scan's activations by one flat fp32 scratch vector; each layer's [C, L] block is contiguous, so the inner
loops run along L and vectorise, three or five taps per pass over the output.
"""

from __future__ import annotations

import numba
import numpy as np
import torch
from torch import nn

CONV, POOL = 0, 1
# columns of the layer table
KIND, CIN, LIN, COUT, LOUT, K, WOFF, BOFF, AIN, AOUT = range(10)


def layer_table(conv: nn.Sequential, length: int) -> tuple[np.ndarray, int]:
    """(table [n_layers, 10] int64, activation scratch size) for a Conv1d / LeakyReLU /
    MaxPool1d stack on scans of `length` rays. Every Conv1d must be followed by the LeakyReLU (the reference's
    layout); anything else is rejected here rather than computed wrongly."""
    mods = [m for m in conv if not isinstance(m, nn.Flatten)]
    rows, ch, ln, woff, aoff = [], 1, length, 0, 0
    i = 0
    while i < len(mods):
        m = mods[i]
        if isinstance(m, nn.Conv1d):
            if not (i + 1 < len(mods) and isinstance(mods[i + 1], nn.LeakyReLU)):
                raise ValueError("fused scan kernel: every Conv1d must be followed by a LeakyReLU")
            if m.stride != (1,) or m.padding != (0,) or m.dilation != (1,) or m.groups != 1 or m.bias is None:
                raise ValueError("fused scan kernel: Conv1d must be stride 1, 'valid', ungrouped, with bias")
            k, out = m.kernel_size[0], m.out_channels
            lout = ln - k + 1
            rows.append((CONV, ch, ln, out, lout, k, woff, woff + out * ch * k, aoff, aoff + ch * ln))
            woff += out * ch * k + out
            i += 2
        elif isinstance(m, nn.MaxPool1d):
            k = m.kernel_size if isinstance(m.kernel_size, int) else m.kernel_size[0]
            stride = m.stride if isinstance(m.stride, int) else m.stride[0]
            if stride != k or m.padding not in (0, (0,)) or m.ceil_mode or m.dilation not in (1, (1,)):
                raise ValueError("fused scan kernel: MaxPool1d must have stride = kernel, no padding")
            out = ch
            lout = ln // k
            rows.append((POOL, ch, ln, out, lout, k, 0, 0, aoff, aoff + ch * ln))
            i += 1
        else:
            raise ValueError(f"fused scan kernel: unsupported layer {type(m).__name__}")
        aoff += ch * ln
        ch, ln = out, lout
    return np.asarray(rows, dtype=np.int64), aoff + ch * ln


@numba.njit(cache=True, fastmath=True, nogil=True)
def _forward_one(acts, theta, table, slope):
    """Runs every layer on one scan whose input is acts[0:l_in of layer 0]; writes each layer's output block."""
    for r in range(table.shape[0]):
        cin, lin, cout, lout, k = table[r, CIN], table[r, LIN], table[r, COUT], table[r, LOUT], table[r, K]
        ain, aout = table[r, AIN], table[r, AOUT]
        if table[r, KIND] == CONV:
            woff, boff = table[r, WOFF], table[r, BOFF]
            for o in range(cout):
                y = acts[aout + o * lout: aout + (o + 1) * lout]
                b = theta[boff + o]
                for j in range(lout):
                    y[j] = b
                for c in range(cin):
                    wb = woff + (o * cin + c) * k
                    xb = ain + c * lin
                    kk = 0
                    while kk + 5 <= k:
                        w0, w1, w2, w3, w4 = (theta[wb + kk], theta[wb + kk + 1], theta[wb + kk + 2],
                                              theta[wb + kk + 3], theta[wb + kk + 4])
                        x = acts[xb + kk: xb + kk + lout + 4]
                        for j in range(lout):
                            y[j] += w0 * x[j] + w1 * x[j + 1] + w2 * x[j + 2] + w3 * x[j + 3] + w4 * x[j + 4]
                        kk += 5
                    while kk + 3 <= k:  # three taps per pass over y: a third of the loads and stores of y
                        w0, w1, w2 = theta[wb + kk], theta[wb + kk + 1], theta[wb + kk + 2]
                        x = acts[xb + kk: xb + kk + lout + 2]
                        for j in range(lout):
                            y[j] += w0 * x[j] + w1 * x[j + 1] + w2 * x[j + 2]
                        kk += 3
                    while kk < k:
                        w = theta[wb + kk]
                        x = acts[xb + kk: xb + kk + lout]
                        for j in range(lout):
                            y[j] += w * x[j]
                        kk += 1
                for j in range(lout):
                    if y[j] < 0.0:
                        y[j] *= slope
        else:
            for c in range(cin):
                for j in range(lout):
                    base = ain + c * lin + j * k
                    m = acts[base]
                    for kk in range(1, k):
                        if acts[base + kk] > m:
                            m = acts[base + kk]
                    acts[aout + c * lout + j] = m


@numba.njit(cache=True, fastmath=True, nogil=True)
def _forward_batch(scans, theta, table, n_acts, slope):
    n, length = scans.shape
    last = table.shape[0] - 1
    out_off = table[last, AOUT]
    n_out = table[last, COUT] * table[last, LOUT]
    out = np.empty((n, n_out), dtype=np.float32)
    acts = np.empty(n_acts, dtype=np.float32)
    for i in range(n):
        acts[:length] = scans[i]
        _forward_one(acts, theta, table, slope)
        out[i] = acts[out_off: out_off + n_out]
    return out


def conv_params(conv: nn.Sequential) -> list[torch.Tensor]:
    """The stack's weights and biases in the order `layer_table` lays them out. Read as attributes, not through
    `parameters()`: inside TorchRL's functional calls (`TensorDict.to_module`) they are plain tensors."""
    return [t for m in conv if isinstance(m, nn.Conv1d) for t in (m.weight, m.bias)]


def leaky_slope(conv: nn.Sequential) -> float:
    slopes = {m.negative_slope for m in conv if isinstance(m, nn.LeakyReLU)}
    if len(slopes) != 1:
        raise ValueError("fused scan kernel: all LeakyReLUs must have one slope")
    return float(slopes.pop())


def fused_forward(scans: torch.Tensor, params: list[torch.Tensor], table: np.ndarray, n_acts: int,
                  slope: float) -> torch.Tensor:
    """scans [N, L] (CPU) -> [N, C * L'] through the stack described by `table`, with `params`' current values
    (no autograd), flattened in (C, L) order as nn.Flatten does."""
    theta = torch.cat([p.detach().reshape(-1) for p in params]).float().numpy()
    x = scans.detach().float().contiguous().numpy()
    return torch.from_numpy(_forward_batch(x, theta, table, n_acts, slope))
