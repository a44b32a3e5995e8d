"""Adapter slot API: listing, counting, extract/insert via safetensors, new slots, freezing."""

from __future__ import annotations

import pytest
import torch
from safetensors.torch import load_file, save_file

from metacontroller.model.nn.adapters import (
    EMBODIMENT,
    TASK,
    adaptive_parameters,
    count_parameters,
    extract_adapter,
    freeze_shared,
    model_for_new_slot,
    model_from_adapter,
    resized_lora,
)
from metacontroller.model.nn.config import ModelConfig
from metacontroller.model.nn.model import MetaController
from metacontroller.model.nn.synthetic import random_batch


def test_adaptive_parameters_are_the_papers(model: MetaController) -> None:
    kinds = adaptive_parameters(model)
    embodiment = {n for n, k in kinds.items() if k == EMBODIMENT}
    assert {"position_embedding", "extras_weight", "extras_bias"} <= embodiment
    assert all(n.startswith("f_s.") for n, k in kinds.items() if k == EMBODIMENT and "." in n)
    assert all(n.startswith("f_m.") for n, k in kinds.items() if k == TASK)
    assert not any(n.startswith(("g.", "h.", "sigma.")) for n in kinds)
    leaves = {n.rsplit(".", 1)[-1] for n, k in kinds.items() if k == TASK}
    assert leaves == {"slot_bias", "lora_a", "lora_b", "gamma"}


def test_count_parameters_adds_up(config: ModelConfig, model: MetaController) -> None:
    counts = count_parameters(model)
    total = sum(p.numel() for p in model.parameters())
    assert counts["shared"] + 2 * counts["per_embodiment_slot"] + 2 * counts["per_task_slot"] == total
    assert counts["per_embodiment_slot"] > config.max_tokens * config.hidden


def test_adapter_round_trip_through_safetensors(config: ModelConfig, model: MetaController, tmp_path) -> None:
    adapter = extract_adapter(model, embodiment=1, task=0)
    save_file(adapter, str(tmp_path / "adapter.safetensors"))
    single = model_from_adapter(model, load_file(str(tmp_path / "adapter.safetensors"))).eval()
    batch = random_batch(config, batch_size=2, S=2, Q=1, J=6, seed=5)
    batch.embodiment[:] = 1
    batch.task[:] = 0
    expected = model.predict(batch)
    batch.embodiment[:] = 0
    torch.testing.assert_close(single.predict(batch), expected, rtol=0, atol=1e-6)
    # The other embodiment slot gives different actions, so the comparison above is not vacuous.
    other = model_from_adapter(model, extract_adapter(model, embodiment=0, task=0)).eval()
    assert (other.predict(batch) - expected).abs().max() > 1e-3


def test_model_from_adapter_rejects_wrong_keys(model: MetaController) -> None:
    adapter = extract_adapter(model, 0, 0)
    adapter.pop(next(iter(adapter)))
    with pytest.raises(ValueError, match="missing"):
        model_from_adapter(model, adapter)


def test_new_slot_copies_source_and_interpolates(config: ModelConfig, model: MetaController) -> None:
    copied = model_for_new_slot(model, embodiment=1, task=1).eval()
    batch = random_batch(config, batch_size=1, S=2, Q=1, J=6, seed=7, pack=False)
    batch.embodiment[:], batch.task[:] = 1, 1
    expected = model.predict(batch)
    batch.embodiment[:], batch.task[:] = 0, 0
    torch.testing.assert_close(copied.predict(batch), expected, rtol=0, atol=1e-6)

    grown = model_for_new_slot(model, embodiment=1, source_tokens=3, target_tokens=4)
    source = model.position_embedding[1, :3].detach()
    target = grown.position_embedding[0, :4].detach()
    torch.testing.assert_close(target[0], source[0])
    torch.testing.assert_close(target[3], source[2])
    torch.testing.assert_close(target[1], (source[0] + 2 * source[1]) / 3)  # at 2/3 of the way


def test_new_slot_at_a_higher_rank_is_the_same_adapter(config: ModelConfig, model: MetaController,
                                                       tmp_path) -> None:
    grown = model_for_new_slot(model, embodiment=1, task=1, rank=2 * config.lora_rank).eval()
    assert grown.f_m.blocks[0].qkv.lora_b.shape[2] == 2 * config.lora_rank
    batch = random_batch(config, batch_size=1, S=2, Q=1, J=6, seed=7, pack=False)
    batch.embodiment[:], batch.task[:] = 1, 1
    expected = model.predict(batch)
    batch.embodiment[:], batch.task[:] = 0, 0
    torch.testing.assert_close(grown.predict(batch), expected, rtol=0, atol=1e-5)
    # Its adapter round-trips at its own rank, and only there.
    save_file(extract_adapter(grown, 0, 0), str(tmp_path / "grown.safetensors"))
    adapter = load_file(str(tmp_path / "grown.safetensors"))
    loaded = model_from_adapter(model, adapter, rank=2 * config.lora_rank).eval()
    torch.testing.assert_close(loaded.predict(batch), expected, rtol=0, atol=1e-5)
    with pytest.raises(ValueError, match="lora_a has shape"):
        model_from_adapter(model, adapter)


def test_lower_rank_keeps_the_best_approximation_of_each_update() -> None:
    torch.manual_seed(0)
    d_in, parts, rank, d_out = 6, 3, 4, 5
    a, b = torch.randn(d_in, parts * rank), torch.randn(parts, rank, d_out)
    cut_a, cut_b = resized_lora(a, b, parts, 2)
    assert cut_a.shape == (d_in, parts * 2) and cut_b.shape == (parts, 2, d_out)
    for p in range(parts):
        update = a.view(d_in, parts, rank)[:, p] @ b[p]
        u, s, vh = torch.linalg.svd(update)
        best = u[:, :2] @ torch.diag(s[:2]) @ vh[:2]
        torch.testing.assert_close(cut_a.view(d_in, parts, 2)[:, p] @ cut_b[p], best, rtol=0, atol=1e-5)
    # A zero update (a fresh slot's) keeps a nonzero down-projection, so the factors still train.
    zero_a, zero_b = resized_lora(a, torch.zeros_like(b), parts, 2)
    assert zero_b.abs().max() == 0 and zero_a.norm(dim=0).min() > 0.99


def test_fresh_task_slot_matches_backbone_without_adaptation(config: ModelConfig) -> None:
    torch.manual_seed(0)
    backbone = MetaController(config).eval()  # slots at initialization
    fresh = model_for_new_slot(backbone, embodiment=0, task=None).eval()
    batch = random_batch(config, batch_size=1, S=2, Q=1, J=6, seed=8, pack=False)
    torch.testing.assert_close(fresh.predict(batch), backbone.predict(batch), rtol=0, atol=1e-6)


def test_fine_tuning_changes_only_adaptive_tensors(config: ModelConfig, model: MetaController) -> None:
    tuned = model_for_new_slot(model, embodiment=0, task=1).train()
    trainable = freeze_shared(tuned)
    kinds = adaptive_parameters(tuned)
    assert {id(p) for p in trainable} == {id(p) for n, p in tuned.named_parameters() if n in kinds}
    before = {n: p.detach().clone() for n, p in tuned.named_parameters()}
    optimizer = torch.optim.AdamW(trainable, lr=1e-2, weight_decay=0.01)
    loss = tuned(random_batch(tuned.config, batch_size=2, S=2, Q=2, J=6, seed=9))
    loss.backward()
    optimizer.step()
    changed = {n for n, p in tuned.named_parameters() if not torch.equal(p, before[n])}
    assert changed, "the optimizer step changed nothing"
    assert changed <= set(kinds), f"frozen tensors changed: {sorted(changed - set(kinds))}"
    assert {"f_m.blocks.0.qkv.lora_b", "position_embedding"} <= changed
