"""Adapter slots: which parameters adapt, extracting one (embodiment, task) adapter, building and freezing.

Adaptive parameters (paper Sec. 3.3, few-shot fine-tuning):
- embodiment slot: the slot tensors of f_s (theta_s^E), p_s^E and the extras projection;
- task slot: the slot tensors of f_m (theta_m^(E,T)).
Every adaptive tensor has the slot as its first dimension. An adapter is a flat ``dict[str, Tensor]``
named ``embodiment.<parameter>`` / ``task.<parameter>`` without the slot dimension, ready for safetensors.
"""

from __future__ import annotations

import math
from dataclasses import replace

import torch
import torch.nn.functional as F
from torch import nn

from .blocks import SLOT_PARAMETER_NAMES, AdaptiveLinear
from .model import MetaController

EMBODIMENT, TASK = "embodiment", "task"
_EMBODIMENT_TENSORS = ("position_embedding", "extras_weight", "extras_bias")


def adaptive_parameters(model: MetaController) -> dict[str, str]:
    """Parameter name -> "embodiment" or "task", for every adaptive tensor of ``model``."""
    kinds = {}
    for name, _ in model.named_parameters():
        stack, leaf = name.split(".", 1)[0], name.rsplit(".", 1)[-1]
        if name in _EMBODIMENT_TENSORS or (stack == "f_s" and leaf in SLOT_PARAMETER_NAMES):
            kinds[name] = EMBODIMENT
        elif stack == "f_m" and leaf in SLOT_PARAMETER_NAMES:
            kinds[name] = TASK
    return kinds


def count_parameters(model: MetaController) -> dict[str, int]:
    """Shared parameters, and parameters per embodiment slot and per task slot."""
    kinds = adaptive_parameters(model)
    counts = {"shared": 0, "per_embodiment_slot": 0, "per_task_slot": 0}
    for name, p in model.named_parameters():
        kind = kinds.get(name)
        if kind is None:
            counts["shared"] += p.numel()
        else:
            counts[f"per_{kind}_slot"] += p[0].numel()
    return counts


def extract_adapter(model: MetaController, embodiment: int, task: int) -> dict[str, torch.Tensor]:
    """One (embodiment slot, task slot) pair as contiguous CPU tensors with stable names."""
    slots = {EMBODIMENT: embodiment, TASK: task}
    params = dict(model.named_parameters())
    return {f"{kind}.{name}": params[name].detach()[slots[kind]].cpu().contiguous()
            for name, kind in adaptive_parameters(model).items()}


def _single_slot_model(backbone: MetaController, rank: int | None = None) -> MetaController:
    """A fresh one-slot model carrying the backbone's shared weights (its slot is still at initialization),
    with LoRA factors of ``rank`` (None: the backbone's)."""
    rank = backbone.config.lora_rank if rank is None else rank
    config = replace(backbone.config, n_embodiment_slots=1, n_task_slots=1, lora_rank=rank)
    model = MetaController(config).to(next(backbone.parameters()).device)
    kinds = adaptive_parameters(backbone)
    shared = {k: v for k, v in backbone.state_dict().items() if k not in kinds}
    missing, unexpected = model.load_state_dict(shared, strict=False)
    if set(missing) != set(kinds) or unexpected:
        raise RuntimeError(f"backbone does not match its config: missing {missing}, unexpected {unexpected}")
    return model


def resized_lora(a: torch.Tensor, b: torch.Tensor, parts: int,
                 rank: int) -> tuple[torch.Tensor, torch.Tensor]:
    """One slot's LoRA factors a (d_in, parts*r), b (parts, r, d_out) at another ``rank``.

    Larger: the same update, the new components as a fresh slot's (random a, zero b). Smaller: the best
    rank-``rank`` approximation of each part's update a b (its SVD), with orthonormal columns in a (a fresh
    slot's scale: unit columns) and the singular values in b, so that a zero update keeps a trainable a.
    """
    d_in, (_, r, d_out) = a.shape[0], b.shape
    if rank == r:
        return a, b
    a = a.reshape(d_in, parts, r)
    if rank > r:
        grown_a = torch.randn(d_in, parts, rank, device=a.device) / math.sqrt(d_in)
        grown_a[:, :, :r] = a
        grown_b = b.new_zeros(parts, rank, d_out)
        grown_b[:, :r] = b
        return grown_a.reshape(d_in, parts * rank), grown_b
    update = torch.einsum("ipr,pro->pio", a, b)  # (parts, d_in, d_out)
    u, s, vh = torch.linalg.svd(update, full_matrices=False)
    cut_a = u[:, :, :rank].permute(1, 0, 2)  # (d_in, parts, rank)
    cut_b = s[:, :rank].unsqueeze(-1) * vh[:, :rank]  # (parts, rank, d_out)
    return cut_a.reshape(d_in, parts * rank).contiguous(), cut_b.contiguous()


@torch.no_grad()
def model_from_adapter(backbone: MetaController, adapter: dict[str, torch.Tensor],
                       rank: int | None = None) -> MetaController:
    """One-slot model (slot 0 / 0) = backbone's shared weights + the given adapter of LoRA ``rank``
    (None: the backbone's)."""
    model = _single_slot_model(backbone, rank)
    params = dict(model.named_parameters())
    kinds = adaptive_parameters(model)
    expected = {f"{kind}.{name}" for name, kind in kinds.items()}
    if set(adapter) != expected:
        raise ValueError(f"adapter keys differ: missing {sorted(expected - set(adapter))}, "
                         f"unexpected {sorted(set(adapter) - expected)}")
    for name, kind in kinds.items():
        value = adapter[f"{kind}.{name}"]
        if value.shape != params[name].shape[1:]:
            raise ValueError(f"adapter tensor {kind}.{name} has shape {tuple(value.shape)}, "
                             f"expected {tuple(params[name].shape[1:])}")
        params[name][0].copy_(value)
    return model


@torch.no_grad()
def model_for_new_slot(backbone: MetaController, embodiment: int | None = None, task: int | None = None,
                       source_tokens: int | None = None, target_tokens: int | None = None,
                       rank: int | None = None) -> MetaController:
    """One-slot model for fine-tuning a new (embodiment, task), with LoRA factors of ``rank`` (None: the
    backbone's).

    The new slot starts as a copy of the backbone's slot ``embodiment`` / ``task`` (its LoRA factors
    ``resized_lora`` to ``rank``), or fresh when None (identity LoRA, zero biases, gamma 1, newly drawn
    p_s^E and extras projection). When the copied embodiment has ``source_tokens`` tokens and the new one
    ``target_tokens``, the first ``source_tokens`` rows of p_s^E are linearly interpolated to
    ``target_tokens`` rows (reacher-three -> reacher-four).
    """
    model = _single_slot_model(backbone, rank)
    source = dict(backbone.named_parameters())
    params = dict(model.named_parameters())
    slots = {EMBODIMENT: embodiment, TASK: task}
    kinds = adaptive_parameters(model)
    for name, kind in kinds.items():
        if slots[kind] is not None and not name.endswith((".lora_a", ".lora_b")):
            params[name][0].copy_(source[name][slots[kind]])
    seen_layers = dict(backbone.named_modules())
    for name, layer in model.named_modules():
        slot = slots.get(kinds.get(f"{name}.lora_a", ""))
        if isinstance(layer, AdaptiveLinear) and slot is not None:
            seen = seen_layers[name]
            assert isinstance(seen, AdaptiveLinear)
            a, b = resized_lora(seen.lora_a[slot], seen.lora_b[slot], layer.parts, model.config.lora_rank)
            layer.lora_a[0].copy_(a)
            layer.lora_b[0].copy_(b)
    if embodiment is not None and source_tokens is not None and target_tokens is not None:
        max_tokens = model.config.max_tokens
        if not (0 < source_tokens <= max_tokens and 0 < target_tokens <= max_tokens):
            raise ValueError(f"token counts {source_tokens!r} -> {target_tokens!r} outside 1..{max_tokens}")
        rows = source["position_embedding"][embodiment, :source_tokens]  # (source_tokens, D)
        resized = F.interpolate(rows.T.unsqueeze(0), size=target_tokens, mode="linear", align_corners=True)
        params["position_embedding"][0, :target_tokens] = resized[0].T  # (target_tokens, D)
    return model


def freeze_shared(model: MetaController, embodiment: bool = True) -> list[nn.Parameter]:
    """Fine-tuning mode: only adaptive parameters keep requires_grad (the task slot's alone with
    ``embodiment=False``: a seen robot keeps its meta-trained one). Returns them (for the optimizer)."""
    kinds = adaptive_parameters(model)
    trained = {name for name, kind in kinds.items() if embodiment or kind == TASK}
    for name, p in model.named_parameters():
        p.requires_grad_(name in trained)
    return [p for name, p in model.named_parameters() if name in trained]
