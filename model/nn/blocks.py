"""Transformer building blocks with per-row adapter slots (bias, LoRA, LayerNorm bias, LayerScale).

Every tensor entering a block keeps the row dimension B first, ``(B, K, L, D)``: K sequences of length L
per row. Adapter slots are chosen per row by a LongTensor ``slot`` of shape (B,), so one batch can mix
embodiments and tasks; the slot factors are gathered once per row and applied with batched matmuls.
A block built with ``n_slots=0`` has no adaptive parameters (g, h).

Slot parameters are named ``slot_bias``, ``lora_a``, ``lora_b`` and ``gamma``; their first dimension is
the slot. A fresh slot (zeros, and gamma 1) leaves the shared backbone unchanged.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from .config import ModelConfig

SLOT_PARAMETER_NAMES = ("slot_bias", "lora_a", "lora_b", "gamma")


class AdaptiveLinear(nn.Module):
    """Linear layer with per-slot bias and LoRA; ``parts`` independent LoRAs for a fused projection (qkv)."""

    def __init__(self, d_in: int, d_out: int, n_slots: int, rank: int, parts: int = 1) -> None:
        super().__init__()
        self.parts, self.d_out = parts, d_out
        self.weight = nn.Parameter(torch.empty(parts * d_out, d_in))
        self.bias = nn.Parameter(torch.zeros(parts * d_out))
        nn.init.normal_(self.weight, std=0.02)
        self.n_slots = n_slots
        if n_slots:
            self.slot_bias = nn.Parameter(torch.zeros(n_slots, parts * d_out))
            # LoRA down-projection random, up-projection zero: a fresh slot is the identity adaptation.
            self.lora_a = nn.Parameter(torch.randn(n_slots, d_in, parts * rank) / math.sqrt(d_in))
            self.lora_b = nn.Parameter(torch.zeros(n_slots, parts, rank, d_out))

    def forward(self, x: torch.Tensor, slot: torch.Tensor | None) -> torch.Tensor:
        """x (B, M, d_in), slot (B,) -> (B, M, parts * d_out)."""
        if slot is None or not self.n_slots:
            return F.linear(x, self.weight, self.bias)
        B, d_in = x.shape[0], x.shape[-1]
        # Merge each row's LoRA into its weight, W^T + A B (B, d_in, parts*d_out): one batched matmul over
        # the row's M tokens replaces a dense matmul plus two low-rank ones and their copies.
        a = self.lora_a[slot].view(B, d_in, self.parts, -1)  # (B, d_in, parts, rank)
        delta = torch.einsum("bipr,bpro->bipo", a, self.lora_b[slot])  # (B, d_in, parts, d_out)
        weight = self.weight.t() + delta.reshape(B, d_in, -1)  # (B, d_in, parts*d_out)
        bias = (self.bias + self.slot_bias[slot]).unsqueeze(1)  # (B, 1, parts*d_out)
        return torch.baddbmm(bias, x, weight)


class AdaptiveLayerNorm(nn.Module):
    """LayerNorm whose bias gets a per-slot offset (BitFit on the norm)."""

    def __init__(self, d: int, n_slots: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.ones(d))
        self.bias = nn.Parameter(torch.zeros(d))
        self.n_slots = n_slots
        if n_slots:
            self.slot_bias = nn.Parameter(torch.zeros(n_slots, d))

    def forward(self, x: torch.Tensor, slot: torch.Tensor | None) -> torch.Tensor:
        """x (B, M, D), slot (B,) -> (B, M, D)."""
        y = F.layer_norm(x, self.weight.shape, self.weight, self.bias)
        if slot is None or not self.n_slots:
            return y
        return y + self.slot_bias[slot].unsqueeze(1)


def attend(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor | None = None,
           causal: bool = False) -> torch.Tensor:
    """``F.scaled_dot_product_attention`` (mask: True = may attend), except in bf16 on CPU.

    There SDPA's kernels ran forward + backward 2.5-3x slower than plain matmul -> softmax -> matmul on
    this model's short sequences, and made attention a third of a bf16 training step. The plain path
    takes the softmax in fp32; a row with every key masked gets uniform weights instead of NaN.
    """
    if q.device.type != "cpu" or q.dtype != torch.bfloat16:
        return F.scaled_dot_product_attention(q, k, v, attn_mask=mask, is_causal=causal)
    scores = (q @ k.transpose(-1, -2)).float() * q.shape[-1] ** -0.5
    if causal:
        L, S = scores.shape[-2:]
        tril = torch.ones(L, S, dtype=torch.bool, device=q.device).tril()
        mask = tril if mask is None else mask & tril
    if mask is not None:
        scores = scores.masked_fill(~mask, torch.finfo(scores.dtype).min)
    return scores.softmax(-1).to(v.dtype) @ v


def dropout(x: torch.Tensor, rate: float, training: bool) -> torch.Tensor:
    """Inverted dropout; on CPU with 15-bit masks cut from 64-bit random words.

    CPU ``bernoulli_`` draws one float per element and took ~16% of a CPU training step; one int64 draw
    gives four masks, 4-5x cheaper. The rate is rounded to a multiple of 2^-15.
    """
    if rate == 0.0 or not training:
        return x
    if x.device.type != "cpu":
        return F.dropout(x, rate, training=True)
    n = x.numel()
    words = torch.empty((n + 3) // 4, dtype=torch.int64, device=x.device).random_()
    chunks = words.view(torch.int16)[:n] & 0x7FFF  # uniform on [0, 2^15) (random_ leaves bit 63 zero)
    keep = (chunks >= round(rate * 2**15)).view(x.shape)
    return x * keep.to(x.dtype) * (1.0 / (1.0 - rate))


def drop_path(x: torch.Tensor, rate: float, training: bool) -> torch.Tensor:
    """Stochastic depth on a residual branch x (B, K, L, D): drop whole sequences (B, K)."""
    if rate == 0.0 or not training:
        return x
    keep = x.new_empty(x.shape[0], x.shape[1], 1, 1).bernoulli_(1.0 - rate)
    return x * keep / (1.0 - rate)


class Block(nn.Module):
    """Pre-LN transformer block: x + attn(LN(x)), then x + MLP(LN(x)), each branch scaled by gamma[slot]."""

    def __init__(self, config: ModelConfig, n_slots: int, drop_path_rate: float) -> None:
        super().__init__()
        D, r = config.hidden, config.lora_rank
        self.heads = config.heads
        self.n_slots = n_slots
        self.dropout = config.dropout
        self.drop_path_rate = drop_path_rate
        self.ln_1 = AdaptiveLayerNorm(D, n_slots)
        self.qkv = AdaptiveLinear(D, D, n_slots, r, parts=3)
        self.out = AdaptiveLinear(D, D, n_slots, r)
        self.ln_2 = AdaptiveLayerNorm(D, n_slots)
        self.fc1 = AdaptiveLinear(D, config.mlp_ratio * D, n_slots, r)
        self.fc2 = AdaptiveLinear(config.mlp_ratio * D, D, n_slots, r)
        if n_slots:
            # LayerScale, one gamma per residual branch, initialized to 1 (paper Table 5).
            self.gamma = nn.Parameter(torch.ones(n_slots, 2, D))

    def attention(self, x: torch.Tensor, slot: torch.Tensor | None, mask: torch.Tensor | None,
                  causal: bool) -> torch.Tensor:
        """Self-attention within each of the K sequences; x (B, K, L, D) -> (B, K*L, D)."""
        B, K, L, D = x.shape
        H = self.heads
        qkv = self.qkv(self.ln_1(x.view(B, K * L, D), slot), slot)  # (B, K*L, 3D)
        # Strided views straight into SDPA: no head-major copy going in, and its output is already
        # token-major, so the transpose back is free too.
        q, k, v = qkv.view(B * K, L, 3, H, D // H).transpose(1, 3).unbind(2)  # (B*K, H, L, hs) each
        y = attend(q, k, v, mask, causal)  # (B*K, H, L, hs)
        y = y.transpose(1, 2).reshape(B, K * L, D)  # (B, K*L, D)
        return dropout(self.out(y, slot), self.dropout, self.training)

    def mlp(self, x: torch.Tensor, slot: torch.Tensor | None) -> torch.Tensor:
        """x (B, M, D) -> (B, M, D)."""
        h = F.gelu(self.fc1(self.ln_2(x, slot), slot))
        return dropout(self.fc2(h, slot), self.dropout, self.training)

    def forward(self, x: torch.Tensor, slot: torch.Tensor | None = None, mask: torch.Tensor | None = None,
                causal: bool = False) -> torch.Tensor:
        """x (B, K, L, D); mask broadcastable to (B*K, heads, L, L), True = may attend."""
        B, K, L, D = x.shape
        a = self.attention(x, slot, mask, causal).view(B, K, L, D)
        if self.n_slots and slot is not None:
            a = a * self.gamma[slot, 0].view(B, 1, 1, D)
        x = x + drop_path(a, self.drop_path_rate, self.training)
        m = self.mlp(x.view(B, K * L, D), slot).view(B, K, L, D)
        if self.n_slots and slot is not None:
            m = m * self.gamma[slot, 1].view(B, 1, 1, D)
        return x + drop_path(m, self.drop_path_rate, self.training)


class Stack(nn.Module):
    """``config.blocks`` blocks with drop-path rising linearly to ``config.drop_path``, then a final LN."""

    def __init__(self, config: ModelConfig, n_slots: int) -> None:
        super().__init__()
        n = config.blocks
        rates = [config.drop_path * i / max(n - 1, 1) for i in range(n)]
        self.blocks = nn.ModuleList(Block(config, n_slots, rate) for rate in rates)
        self.ln_f = AdaptiveLayerNorm(config.hidden, n_slots)

    def forward(self, x: torch.Tensor, slot: torch.Tensor | None = None, mask: torch.Tensor | None = None,
                causal: bool = False) -> torch.Tensor:
        """x (B, K, L, D) -> (B, K, L, D)."""
        x = x.contiguous()  # the blocks view (B, K, L, D) as (B, K*L, D)
        for block in self.blocks:
            x = block(x, slot, mask, causal)
        B, K, L, D = x.shape
        return self.ln_f(x.view(B, K * L, D), slot).view(B, K, L, D)
