"""Shapes, masks and slots of the MetaController forward pass."""

from __future__ import annotations

from dataclasses import fields

import pytest
import torch

from metacontroller.model.nn.batch import PAD, EpisodeBatch
from metacontroller.model.nn.blocks import Block, attend
from metacontroller.model.nn.config import ModelConfig
from metacontroller.model.nn.model import MetaController
from metacontroller.model.nn.synthetic import random_batch


def clone(batch: EpisodeBatch) -> EpisodeBatch:
    return EpisodeBatch(**{f.name: getattr(batch, f.name).clone() for f in fields(batch)})


def test_shapes_loss_and_gradients(config: ModelConfig, model: MetaController, batch: EpisodeBatch) -> None:
    batch.check(config.max_tokens)
    assert model.predict(batch).shape == batch.query_actions.shape
    model.train()
    loss = model(batch)
    assert loss.ndim == 0 and torch.isfinite(loss)
    loss.backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None]
    assert not missing, f"parameters unused by the forward pass: {missing}"


def test_paper_and_cpu_sizes_build() -> None:
    assert MetaController(ModelConfig.small()).config.hidden == 128
    paper = ModelConfig()
    assert (paper.hidden, paper.blocks, paper.heads, paper.lora_rank) == (512, 6, 4, 16)


@pytest.mark.parametrize("field, value", [("hidden", 30), ("blocks", 0), ("dropout", 1.5), ("heads", -1)])
def test_config_errors_quote_the_value(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=str(value)):
        ModelConfig(**{"hidden": 32, "heads": 4, field: value})


def test_causality(model: MetaController, batch: EpisodeBatch) -> None:
    batch.query_valid[:] = True
    before = model.predict(batch)
    changed = clone(batch)
    changed.query_states[:, :, 3:] += 1.0
    after = model.predict(changed)
    torch.testing.assert_close(after[:, :, :3], before[:, :, :3], rtol=0, atol=1e-6)
    assert (after[:, :, 3:] - before[:, :, 3:]).abs().max() > 1e-3


def test_group_isolation(model: MetaController, batch: EpisodeBatch) -> None:
    row = 1  # packed: group 0 = columns 0..2, group 1 = columns 3..4, column 5 padding
    assert batch.group[row].tolist() == [0, 0, 0, 1, 1, -1]
    before = model.predict(batch)
    changed = clone(batch)
    changed.query_states[row, :, :, 3:5] += 1.0
    changed.support_states[row, :, :, 3:5] -= 1.0
    changed.support_actions[row, :, :, 3:5] *= -1.0
    after = model.predict(changed)
    valid = batch.query_valid[row]
    torch.testing.assert_close(after[row, :, :, :3][valid], before[row, :, :, :3][valid], rtol=0, atol=1e-6)
    assert (after[row, :, :, 3:5][valid] - before[row, :, :, 3:5][valid]).abs().max() > 1e-3


def test_padding_invariance(model: MetaController, batch: EpisodeBatch) -> None:
    before = model.predict(batch)
    changed = clone(batch)
    pad = (batch.kind == PAD)[:, None, None, :]  # (B, 1, 1, J)
    changed.query_states += 5.0 * pad.unsqueeze(-1)
    changed.support_states -= 5.0 * pad.unsqueeze(-1)
    changed.support_states[~batch.support_valid] = 7.0  # padded time steps
    changed.support_actions[~batch.support_valid] = 0.9
    changed.query_states[~batch.query_valid] = -7.0
    after = model.predict(changed)
    keep = batch.query_valid.unsqueeze(-1) & (batch.kind != PAD)[:, None, None, :]  # (B, Q, T, J)
    assert pad.any() and (~batch.support_valid).any() and (~batch.query_valid).any()
    torch.testing.assert_close(after[keep], before[keep], rtol=0, atol=1e-6)


def test_actuated_streams_equal_every_stream(config: ModelConfig, model: MetaController, perturb) -> None:
    """predict runs f_m, g, sigma and h on the actuated tokens only; the stages run on every token's
    stream, as the paper writes them, give the same actions on those tokens."""
    perturb(model, None, 0)
    perturb(model, None, 1)
    batch = random_batch(config, batch_size=4, S=2, Q=2, J=6, seed=5, short_windows=True)
    assert (batch.actuated.sum(1) != batch.actuated.sum(1).max()).any()  # rows of different counts
    S = batch.support_states.shape[1]
    with torch.no_grad():
        states = torch.cat([batch.support_states, batch.query_states], dim=1)
        x = model.embed(states, batch.kind, batch.actuated, batch.position, batch.embodiment)
        m = model.motion(model.structure(x, batch.group, batch.embodiment), batch.task)
        k, v, mask = model.sigma.keys_values(m[:, :S], model.encode_actions(batch.support_actions),
                                             batch.support_valid)
        every = model.decode(model.sigma(m[:, S:], k, v, mask))  # (B, Q, T, J)
        predicted = model.predict(batch)
    actuated = batch.actuated[:, None, None, :].expand_as(every)
    torch.testing.assert_close(predicted[actuated], every[actuated], rtol=0, atol=1e-6)
    assert bool((predicted[~actuated] == 0).all())


@pytest.mark.parametrize("kind", ["embodiment", "task"])
def test_slot_isolation(config: ModelConfig, model: MetaController, perturb, kind: str) -> None:
    batch = random_batch(config, batch_size=4, S=2, Q=2, J=6, seed=3)
    slot_of_row = getattr(batch, kind)
    assert slot_of_row.tolist() == [0, 1, 0, 1]
    before = model.predict(batch)
    perturb(model, kind, slot=1)
    after = model.predict(batch)
    rows0, rows1 = slot_of_row == 0, slot_of_row == 1
    torch.testing.assert_close(after[rows0], before[rows0], rtol=0, atol=1e-6)
    assert (after[rows1] - before[rows1]).abs().max() > 1e-3


def test_fresh_slot_is_identity_adaptation(config: ModelConfig) -> None:
    torch.manual_seed(0)
    plain = Block(config, n_slots=0, drop_path_rate=0.0).eval()
    slotted = Block(config, n_slots=3, drop_path_rate=0.0).eval()
    missing, unexpected = slotted.load_state_dict(plain.state_dict(), strict=False)
    assert not unexpected
    assert {m.rsplit(".", 1)[-1] for m in missing} == {"slot_bias", "lora_a", "lora_b", "gamma"}
    x = torch.randn(3, 4, 5, config.hidden)
    with torch.no_grad():
        torch.testing.assert_close(slotted(x, torch.tensor([0, 2, 1])), plain(x), rtol=0, atol=1e-6)
        slotted.qkv.lora_b[1].add_(0.5)  # a trained slot does adapt
        assert (slotted(x, torch.tensor([1, 1, 1])) - plain(x)).abs().max() > 1e-3


def test_check_rejects_left_padding(batch: EpisodeBatch) -> None:
    batch.query_valid[0, 0] = torch.tensor([False, True, True, True, True])
    with pytest.raises(ValueError, match="prefix"):
        batch.check()


@pytest.mark.parametrize("kind", ["none", "causal", "mask", "mask+causal"])
def test_bf16_cpu_attention_matches_sdpa(kind: str) -> None:
    torch.manual_seed(0)
    q, k, v = torch.randn(3, 6, 2, 7, 8).unbind(0)  # (N, H, L, hs) each
    mask = torch.rand(6, 1, 7, 7) > 0.3 if "mask" in kind else None
    if mask is not None:
        mask[..., 0] = True  # every query may attend somewhere (SDPA gives NaN otherwise)
    causal = "causal" in kind
    full = mask & torch.ones(7, 7, dtype=torch.bool).tril() if mask is not None and causal else mask
    expected = torch.nn.functional.scaled_dot_product_attention(q, k, v, attn_mask=full,
                                                                is_causal=causal and mask is None)
    q16, k16, v16 = (x.bfloat16().requires_grad_() for x in (q, k, v))
    got = attend(q16, k16, v16, mask, causal)
    assert got.dtype == torch.bfloat16
    torch.testing.assert_close(got.float(), expected, atol=3e-2, rtol=3e-2)
    got.float().sum().backward()
    assert all(torch.isfinite(x.grad).all() for x in (q16, k16, v16))
