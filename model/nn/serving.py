"""Serving fast path: one adapter's model and demos compiled into plain dense tensors, then one step per call.

``ServingModel.build`` runs once per adapter. It folds the one-slot model's adapters into ordinary weights
(LoRA ``W + (A B)^T``, slot biases into the linear and LayerNorm biases, LayerScale gamma into the branch's
output projection, the attention scale 1/sqrt(hs) into the query rows, an adapter's action gain into the
head), turns the token layout into one embedding weight and bias per token, and lays sigma's demo keys and
values out for SDPA's fused kernel.
``FastStepPolicy`` then does per control step what ``StepPolicy`` does, with the same numbers in fp32:
embed and f_s for the new step only, f_m over the window, sigma, and h (whose last block runs on the last
position only: the step returns that position's action). f_s is the only stage that mixes tokens, so f_m,
sigma and h run on the streams of the actuated tokens only, whose actions are all that a step returns
(hopper: 4 of 8 tokens, 1.6x faster). ``step_many`` steps K sessions of one adapter in one pass, so sigma
streams the demo keys and values once for all of them.

``dtype=torch.bfloat16`` stores every folded weight and sigma's keys and values in bf16 and runs the whole
step in bf16 (AMX on this project's CPUs): about as fast as fp32 for one session, ~1.5x faster for 8-16
sessions stepped together (``python -m metacontroller.model.nn.bench --serving``); actions come back in fp32.
Run single-threaded (see ``metacontroller.model.policy``): at B=1 a second OpenMP thread only adds
barrier waits, and under CPU contention those waits dominate.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F

from .batch import GLOBAL, HINGE, PAD, SLIDE
from .blocks import AdaptiveLayerNorm, AdaptiveLinear, Block, Stack
from .inference import DemoCache
from .model import MetaController

Pair = tuple[torch.Tensor, torch.Tensor]
"""A (weight, bias) of a linear or LayerNorm."""


def _linear(layer: AdaptiveLinear | torch.nn.Linear, slot: int | None,
            scale: torch.Tensor | None = None) -> Pair:
    """Dense (weight (out, in), bias (out,)) of one slot; output rows times ``scale`` (out,) if given."""
    weight, bias = layer.weight.detach(), layer.bias.detach()
    if isinstance(layer, AdaptiveLinear) and layer.n_slots and slot is not None:
        d_in = weight.shape[1]
        a = layer.lora_a[slot].view(d_in, layer.parts, -1)  # (d_in, parts, rank)
        delta = torch.einsum("ipr,pro->ipo", a, layer.lora_b[slot]).reshape(d_in, -1)  # (d_in, parts*d_out)
        weight = weight + delta.t()
        bias = bias + layer.slot_bias[slot]
    if scale is not None:
        weight, bias = weight * scale.unsqueeze(1), bias * scale
    return weight.contiguous(), bias.contiguous()


def _norm(norm: AdaptiveLayerNorm, slot: int | None) -> Pair:
    """LayerNorm (weight, bias) of one slot: the slot's bias offset is just more bias."""
    bias = norm.bias.detach()
    if norm.n_slots and slot is not None:
        bias = bias + norm.slot_bias[slot]
    return norm.weight.detach().contiguous(), bias.contiguous()


@dataclass(frozen=True)
class DenseBlock:
    """One pre-LN block with its slot folded in: plain LayerNorms and linears, nothing per call."""

    ln_1: Pair
    qkv: Pair
    """(3D, D), (3D,): q rows already scaled by 1/sqrt(hs)."""
    out: Pair
    """gamma[0] folded in."""
    ln_2: Pair
    fc1: Pair
    fc2: Pair
    """gamma[1] folded in."""

    @classmethod
    def fold(cls, block: Block, slot: int | None) -> DenseBlock:
        D = block.out.d_out
        scale = torch.ones(3 * D)
        scale[:D] = 1.0 / math.sqrt(D // block.heads)
        adapted = block.n_slots and slot is not None
        gammas = (block.gamma[slot, 0], block.gamma[slot, 1]) if adapted else (None, None)
        return cls(ln_1=_norm(block.ln_1, slot), qkv=_linear(block.qkv, slot, scale),
                   out=_linear(block.out, slot, gammas[0]), ln_2=_norm(block.ln_2, slot),
                   fc1=_linear(block.fc1, slot), fc2=_linear(block.fc2, slot, gammas[1]))

    def __call__(self, x: torch.Tensor, heads: int, mask: torch.Tensor | None = None, causal: bool = False,
                 last_only: bool = False, last: torch.Tensor | None = None) -> torch.Tensor:
        """x (B, L, D), mask (L, L) True = may attend -> (B, L, D), or (B, 1, D) if ``last_only``.

        ``last_only`` returns position L-1, or with ``last`` (B,) position ``last[b]`` of row b, whose query
        then attends to positions <= it (right-padded rows of different lengths)."""
        B, L, D = x.shape
        h = F.layer_norm(x, (D,), *self.ln_1)
        qkv = F.linear(h, *self.qkv).view(B, L, 3, heads, D // heads)
        q, k, v = qkv.permute(2, 0, 3, 1, 4)  # (B, H, L, hs) each, strided views
        if last_only and last is None:  # the last position attends to every position: no mask needed
            q, x, causal = q[:, :, -1:], x[:, -1:], False
        elif last_only and last is not None:
            rows = torch.arange(B)
            q, x, causal = q[rows, :, last].unsqueeze(2), x[rows, last].unsqueeze(1), False
            mask = (torch.arange(L) <= last.unsqueeze(1)).view(B, 1, 1, L)
        # SDPA's fused CPU kernel beats matmul-softmax-matmul even at L=10 (107 vs 167 us per f_m block);
        # the scale is already in q.
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, is_causal=causal, scale=1.0)
        x = x + F.linear(y.transpose(1, 2).reshape(B, -1, D), *self.out)  # (B, Lq, D)
        h = F.gelu(F.linear(F.layer_norm(x, (D,), *self.ln_2), *self.fc1))
        return x + F.linear(h, *self.fc2)


def _stack(stack: Stack, slot: int | None) -> tuple[tuple[DenseBlock, ...], Pair]:
    blocks: Sequence[Block] = stack.blocks  # type: ignore[assignment]  # an nn.ModuleList of Blocks
    return tuple(DenseBlock.fold(b, slot) for b in blocks), _norm(stack.ln_f, slot)


@dataclass(frozen=True)
class ServingModel:
    """Everything one step needs, for one adapter and one demo set; shared by all sessions of the adapter."""

    heads: int
    history: int
    embed_weight: torch.Tensor
    """(J, 3, D): each token's input projection (slide, hinge, extras or zero for padding)."""
    embed_bias: torch.Tensor
    """(J, 1, D): projection bias + p_s^E + actuated embedding."""
    structure_mask: torch.Tensor | None
    """(J, J) f_s mask, True = may attend; None when every token sees every token."""
    streams: torch.Tensor
    """(A,) indices of the actuated tokens, the streams that f_m, sigma and h run on (as ``DemoCache``'s)."""
    f_s: tuple[DenseBlock, ...]
    f_s_norm: Pair
    time_embedding: torch.Tensor
    """p_m (T, D)."""
    f_m: tuple[DenseBlock, ...]
    f_m_norm: Pair
    sigma_q: Pair
    """(D, D), (D,): 1/sqrt(hs) folded in."""
    keys: torch.Tensor
    """(A*H, N, hs): valid demo keys of the actuated tokens, contiguous as SDPA's fused kernel wants them."""
    values: torch.Tensor
    """(A*H, N, hs)."""
    sigma_out: Pair
    h: tuple[DenseBlock, ...]
    h_norm: Pair
    head: Pair
    """(1, D), (1,)."""

    @classmethod
    @torch.no_grad()
    def build(cls, model: MetaController, cache: DemoCache, dtype: torch.dtype = torch.float32,
              action_gain: float = 1.0) -> ServingModel:
        """Fold a CPU ``model`` and its demo ``cache`` (from ``prepare``) into dense tensors of ``dtype``;
        ``action_gain`` multiplies the head's output before its tanh (an adapter's ``action_gain``)."""
        if next(model.parameters()).device.type != "cpu":
            raise ValueError("ServingModel is the CPU serving path; build it from a CPU model")
        config = model.config
        D, H, T = config.hidden, config.heads, config.history
        e, t = int(cache.embodiment[0]), int(cache.task[0])
        kind, actuated, position, group = cache.kind[0], cache.actuated[0], cache.position[0], cache.group[0]
        J = kind.shape[0]
        per_kind = {SLIDE: (model.proj_slide.weight.t(), model.proj_slide.bias),
                    HINGE: (model.proj_hinge.weight.t(), model.proj_hinge.bias),
                    GLOBAL: (model.extras_weight[e], model.extras_bias[e]),
                    PAD: (torch.zeros(3, D), torch.zeros(D))}
        weight = torch.stack([per_kind[int(k)][0] for k in kind])  # (J, 3, D)
        bias = torch.stack([per_kind[int(k)][1] for k in kind])  # (J, D)
        token = model.position_embedding[e, position] + actuated.unsqueeze(-1) * model.actuated_embedding
        bias = bias + token  # (J, D)
        same = (group.unsqueeze(1) == group.unsqueeze(0)) & (group != -1).unsqueeze(0)  # as in structure()
        mask = same | torch.eye(J, dtype=torch.bool)
        f_s, f_s_norm = _stack(model.f_s, e)
        f_m, f_m_norm = _stack(model.f_m, t)
        h, h_norm = _stack(model.h, None)
        # Invalid demo steps are masked keys in the reference; dropping them is the same softmax.
        valid = cache.key_mask.reshape(-1)
        keys = cache.keys[0][:, valid]  # (A*H, N, hs)
        values = cache.values[0][:, valid]  # (A*H, N, hs)
        return _cast(cls(
            heads=H, history=T, embed_weight=weight.contiguous(), embed_bias=bias.unsqueeze(1).contiguous(),
            structure_mask=None if bool(mask.all()) else mask, streams=cache.streams[0],
            f_s=f_s, f_s_norm=f_s_norm, time_embedding=model.time_embedding_m.detach().contiguous(),
            f_m=f_m, f_m_norm=f_m_norm,
            sigma_q=_linear(model.sigma.q, None, torch.full((D,), 1.0 / math.sqrt(D // H))),
            keys=keys.contiguous(), values=values.contiguous(),
            sigma_out=_linear(model.sigma.out, None), h=h, h_norm=h_norm,
            head=_linear(model.head, None, torch.full((1,), float(action_gain))),
        ), dtype)

    @property
    def dtype(self) -> torch.dtype:
        return self.embed_weight.dtype


def _cast(value: Any, dtype: torch.dtype) -> Any:
    """``value`` with every floating tensor inside (dataclasses, tuples) converted to ``dtype``."""
    if isinstance(value, torch.Tensor):
        return value.to(dtype) if value.is_floating_point() else value
    if isinstance(value, tuple):
        return tuple(_cast(v, dtype) for v in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.replace(value, **{f.name: _cast(getattr(value, f.name), dtype)
                                             for f in dataclasses.fields(value)})  # fmt: skip
    return value


class FastStepPolicy:
    """``StepPolicy`` on a ``ServingModel``: ``reset()`` at episode start, ``step(state)`` per control step.

    The actuated tokens' f_s outputs of the last T steps live in an (A, 2T, D) buffer written twice (at i
    and i+T), so the window in time order is always the contiguous slice [i+1-L, i+1) of dim 1 without any
    copy or shift.
    """

    def __init__(self, serving: ServingModel) -> None:
        self.serving = serving
        A, D = len(serving.streams), serving.embed_weight.shape[2]
        self.buffer = torch.zeros(A, 2 * serving.history, D, dtype=serving.dtype)
        self.length = 0
        self.next = 0

    def reset(self) -> None:
        """Forget the state history (new episode)."""
        self.length = 0
        self.next = 0

    def step(self, state: torch.Tensor) -> torch.Tensor:
        """state (J, 3) -> per-token action (J,) for this step; 0 on the tokens without an actuator."""
        return step_many([self], state.unsqueeze(0))[0]

    def push(self, z: torch.Tensor) -> torch.Tensor:
        """Append this step's f_s output z (A, D) -> the window (A, L, D) in time order, a view."""
        T = self.serving.history
        i = self.next
        self.buffer[:, i] = z
        self.buffer[:, i + T] = z
        self.next = (i + 1) % T
        self.length = L = min(self.length + 1, T)
        return self.buffer[:, i + T + 1 - L:i + T + 1]


@torch.inference_mode()
def step_many(policies: Sequence[FastStepPolicy], states: torch.Tensor) -> torch.Tensor:
    """One control step of K sessions of the same ``ServingModel`` at once: states (K, J, 3) -> fp32 (K, J),
    0 on the tokens without an actuator.

    Each row equals that policy's own ``step``. sigma's keys and values are streamed once for all K (it
    is memory-bound), and every other op runs once instead of K times. Windows of different lengths
    (sessions in their first T steps) are right-padded: f_m and h are causal, so a valid position never
    sees the padding, and h's last block reads each row's own last position.
    """
    s = policies[0].serving
    if any(p.serving is not s for p in policies):
        raise ValueError("step_many needs policies of one ServingModel")
    H = s.heads
    J, _, D = s.embed_weight.shape
    K = len(policies)
    states = states.to(s.dtype)
    x = torch.baddbmm(s.embed_bias, states.transpose(0, 1), s.embed_weight)  # (J, K, D)
    x = x.transpose(0, 1)  # (K, J, D)
    for block in s.f_s:
        x = block(x, H, s.structure_mask)
    z = F.layer_norm(x, (D,), *s.f_s_norm)[:, s.streams]  # (K, A, D): the streams that get an action
    A = z.shape[1]
    windows = [p.push(zk) for p, zk in zip(policies, z, strict=True)]
    lengths = [w.shape[1] for w in windows]
    L = max(lengths)
    ragged = min(lengths) != L
    if ragged:  # right-padded to L
        window = torch.zeros(K, A, L, D, dtype=s.dtype)
        for k, w in enumerate(windows):
            window[k, :, :w.shape[1]] = w
    else:
        window = torch.stack(windows)  # (K, A, L, D)
    x = (window + s.time_embedding[:L]).view(K * A, L, D)
    for block in s.f_m:
        x = block(x, H, causal=True)
    m = F.layer_norm(x, (D,), *s.f_m_norm)  # (K*A, L, D)
    hs = D // H
    # One (A*H, K*L, hs) query matrix per joint and head against that joint's keys: K sessions, one read.
    q = F.linear(m, *s.sigma_q).view(K, A, L, H, hs).permute(1, 3, 0, 2, 4).reshape(1, A * H, K * L, hs)
    # SDPA's fused CPU kernel never writes the (K*L, N) scores: 1.6x faster than bmm-softmax-bmm at
    # K*L=160, N=2500 (equal at K=1). Its fast path wants contiguous 4-d inputs: a transposed view or 3-d
    # tensors ran 3-6x slower.
    keys, values = s.keys.unsqueeze(0), s.values.unsqueeze(0)
    y = F.scaled_dot_product_attention(q, keys, values, scale=1.0)
    y = y.view(A, H, K, L, hs).permute(2, 0, 3, 1, 4).reshape(K * A, L, D)
    x = F.linear(y, *s.sigma_out)  # v_hat (K*A, L, D)
    *first, final = s.h
    for block in first:
        x = block(x, H, causal=True)
    last = torch.tensor(lengths).repeat_interleave(A) - 1 if ragged else None
    x = final(x, H, causal=True, last_only=True, last=last)  # (K*A, 1, D)
    y = F.layer_norm(x.view(K * A, D), (D,), *s.h_norm)
    actions = torch.zeros(K, J)
    actions[:, s.streams] = torch.tanh(F.linear(y, *s.head)).view(K, A).float()
    return actions
