"""The Meta-Controller network (paper Sec. 3.2): state encoder f = f_m . f_s, policy pi = h . sigma . g.

Shapes: B rows (episodes), N windows per row (S support + Q query), T steps, J tokens, D hidden.
f_s works on per-step token sets ``(B, N*T, J, D)``; the time stacks f_m, g and h on per-joint streams
``(B, N*A, T, D)``. f_s is the only stage that mixes tokens, and the loss reads actuated tokens only, so the
streams after f_s are the A actuated tokens of each row (``actuated_streams``): an unactuated token's
stream would feed nothing but its own discarded action (hopper: 4 of 8 tokens).
Each method below is one stage and is reused by the step-wise inference.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from .batch import GLOBAL, HINGE, SLIDE, EpisodeBatch
from .bc import bc_loss
from .blocks import Stack, attend, dropout
from .config import ModelConfig


def actuated_streams(actuated: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """actuated (B, J) -> the token index of each row's streams (B, A) and which of them are real (B, A).

    A is the most actuated tokens of any row; a row with fewer is padded with its unactuated tokens (f_m's
    task slot is per row, so its rows keep one length). Real streams come first, in token order.
    """
    order = torch.argsort((~actuated).to(torch.uint8), dim=1, stable=True)[:, :int(actuated.sum(1).max())]
    return order, actuated.gather(1, order)


def gather_streams(x: torch.Tensor, order: torch.Tensor, dim: int) -> torch.Tensor:
    """The tokens ``order`` (B, A) of x's token axis ``dim`` (x's first axis is B)."""
    shape = [1] * x.dim()
    shape[0], shape[dim] = order.shape
    return x.gather(dim, order.view(shape).expand(*x.shape[:dim], order.shape[1], *x.shape[dim + 1:]))


class Matching(nn.Module):
    """sigma: multi-head cross-attention per joint (paper Eq. 6, implemented as in VTM / Chameleon).

    Queries are query motion features m_{j,t}, keys the support motion features m^i_{j,t'} of the same
    joint over all support windows and steps, values the support action features v^i_{j,t'} = g(a).
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        D = config.hidden
        self.heads = config.heads
        self.q = nn.Linear(D, D)
        self.k = nn.Linear(D, D)
        self.v = nn.Linear(D, D)
        self.out = nn.Linear(D, D)

    def keys_values(self, m_s: torch.Tensor, v_s: torch.Tensor,
                    valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Demo side, depends only on the demos: m_s, v_s (B, S, J, T, D), valid (B, S, T).

        Returns keys and values (B, J*H, S*T, hs) and the key mask (B, 1, 1, S*T).
        """
        B, S, J, T, D = m_s.shape
        H = self.heads
        k = self.k(m_s).view(B, S, J, T, H, D // H).permute(0, 2, 4, 1, 3, 5)  # (B, J, H, S, T, hs)
        v = self.v(v_s).view(B, S, J, T, H, D // H).permute(0, 2, 4, 1, 3, 5)  # (B, J, H, S, T, hs)
        k = k.reshape(B, J * H, S * T, D // H)  # (B, J*H, S*T, hs)
        v = v.reshape(B, J * H, S * T, D // H)  # (B, J*H, S*T, hs)
        return k, v, valid.reshape(B, 1, 1, S * T)

    def forward(self, m_q: torch.Tensor, k: torch.Tensor, v: torch.Tensor,
                mask: torch.Tensor) -> torch.Tensor:
        """m_q (B, Q, J, T, D) and ``keys_values`` output -> matched action features v_hat (B, Q, J, T, D)."""
        B, Q, J, T, D = m_q.shape
        H = self.heads
        q = self.q(m_q).view(B, Q, J, T, H, D // H).permute(0, 2, 4, 1, 3, 5)  # (B, J, H, Q, T, hs)
        q = q.reshape(B, J * H, Q * T, D // H)  # (B, J*H, Q*T, hs)
        y = attend(q, k, v, mask)  # (B, J*H, Q*T, hs)
        y = y.view(B, J, H, Q, T, D // H).permute(0, 3, 1, 4, 2, 5)  # (B, Q, J, T, H, hs)
        return self.out(y.reshape(B, Q, J, T, D))  # (B, Q, J, T, D)


class MetaController(nn.Module):
    """Few-shot imitation policy over joint-level tokens, with embodiment and task adapter slots."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        D, E = config.hidden, config.n_embodiment_slots
        # Token input projections: slide and hinge are shared across embodiments, the global (extras)
        # token has a per-embodiment projection because its features mean different things per body.
        self.proj_slide = nn.Linear(3, D)
        self.proj_hinge = nn.Linear(3, D)
        bound = 1.0 / math.sqrt(3.0)
        self.extras_weight = nn.Parameter(torch.empty(E, 3, D).uniform_(-bound, bound))
        self.extras_bias = nn.Parameter(torch.empty(E, D).uniform_(-bound, bound))
        self.actuated_embedding = nn.Parameter(torch.randn(D) * 0.02)
        # p_s^E, one vector per token position of each embodiment.
        self.position_embedding = nn.Parameter(torch.randn(E, config.max_tokens, D) * 0.02)
        self.f_s = Stack(config, E)
        self.time_embedding_m = nn.Parameter(torch.randn(config.history, D) * 0.02)  # p_m
        self.f_m = Stack(config, config.n_task_slots)
        self.action_proj = nn.Linear(1, D)
        self.time_embedding_g = nn.Parameter(torch.randn(config.history, D) * 0.02)  # p_g
        self.g = Stack(config, 0)
        self.sigma = Matching(config)
        self.h = Stack(config, 0)
        self.head = nn.Linear(D, 1)

    def embed(self, states: torch.Tensor, kind: torch.Tensor, actuated: torch.Tensor, position: torch.Tensor,
              embodiment: torch.Tensor) -> torch.Tensor:
        """Token embedding s_t + p_s^E: states (B, N, T, J, 3), layout (B, J) -> (B, N, T, J, D)."""
        B, N, T, J, _ = states.shape
        x = states.view(B, N * T, J, 3)  # (B, N*T, J, 3)
        extras = torch.einsum("bnjc,bcd->bnjd", x, self.extras_weight[embodiment])  # (B, N*T, J, D)
        extras = extras + self.extras_bias[embodiment].view(B, 1, 1, -1)
        k = kind.view(B, 1, J, 1)
        x = torch.where(k == SLIDE, self.proj_slide(x),
                        torch.where(k == HINGE, self.proj_hinge(x),
                                    torch.where(k == GLOBAL, extras, 0.0)))  # (B, N*T, J, D); PAD -> 0
        token = self.position_embedding[embodiment.unsqueeze(1), position]  # (B, J, D)
        token = token + actuated.unsqueeze(-1) * self.actuated_embedding  # (B, J, D)
        x = x + token.unsqueeze(1)  # (B, N*T, J, D)
        return dropout(x, self.config.dropout, self.training).view(B, N, T, J, -1)

    def structure(self, x: torch.Tensor, group: torch.Tensor, embodiment: torch.Tensor) -> torch.Tensor:
        """f_s: bidirectional attention across the joints of one packed instance at each step.

        x (B, N, T, J, D), group (B, J) -> z (B, N, T, J, D).
        """
        B, N, T, J, D = x.shape
        same = (group.unsqueeze(2) == group.unsqueeze(1)) & (group != -1).unsqueeze(1)  # (B, J, J)
        # A padding token attends to itself only, so no row of the mask is empty (SDPA would give NaN).
        mask = same | torch.eye(J, dtype=torch.bool, device=x.device)
        mask = mask.unsqueeze(1).expand(B, N * T, J, J).reshape(B * N * T, 1, J, J)  # (B*N*T, 1, J, J)
        z = self.f_s(x.view(B, N * T, J, D), embodiment, mask)  # (B, N*T, J, D)
        return z.view(B, N, T, J, D)

    def motion(self, z: torch.Tensor, task: torch.Tensor) -> torch.Tensor:
        """f_m: causal attention along time per joint, + p_m: z (B, N, T, J, D) -> m (B, N, J, T, D)."""
        B, N, T, J, D = z.shape
        x = z.transpose(2, 3) + self.time_embedding_m[:T]  # (B, N, J, T, D)
        m = self.f_m(x.reshape(B, N * J, T, D), task, causal=True)  # (B, N*J, T, D)
        return m.view(B, N, J, T, D)

    def encode_actions(self, actions: torch.Tensor) -> torch.Tensor:
        """g: scalar action -> linear -> causal transformer along time. (B, S, T, J) -> v (B, S, J, T, D)."""
        B, S, T, J = actions.shape
        a = actions.transpose(2, 3).reshape(B, S * J, T, 1)  # (B, S*J, T, 1)
        x = dropout(self.action_proj(a) + self.time_embedding_g[:T], self.config.dropout, self.training)
        return self.g(x, causal=True).view(B, S, J, T, -1)

    def decode(self, v_hat: torch.Tensor) -> torch.Tensor:
        """h: causal transformer along time, linear, tanh: v_hat (B, Q, J, T, D) -> action (B, Q, T, J)."""
        B, Q, J, T, D = v_hat.shape
        y = self.h(v_hat.reshape(B, Q * J, T, D), causal=True)  # (B, Q*J, T, D)
        a = torch.tanh(self.head(y)).view(B, Q, J, T)  # (B, Q, J, T)
        return a.transpose(2, 3)

    def predict(self, batch: EpisodeBatch) -> torch.Tensor:
        """Predicted per-token actions of the query windows (B, Q, T, J); 0 on unactuated tokens."""
        S = batch.support_states.shape[1]
        # Support and query share f = f_m . f_s, so both pass through it in one call.
        states = torch.cat([batch.support_states, batch.query_states], dim=1)  # (B, S+Q, T, J, 3)
        x = self.embed(states, batch.kind, batch.actuated, batch.position, batch.embodiment)
        order, real = actuated_streams(batch.actuated)  # (B, A)
        z = gather_streams(self.structure(x, batch.group, batch.embodiment), order, 3)  # (B, S+Q, T, A, D)
        m = self.motion(z, batch.task)  # (B, S+Q, A, T, D)
        # g, sigma and h have no slots, so from here each actuated token is a row of its own, and the
        # padding streams of rows with fewer actuated tokens than A drop out (meta-training batches: A is
        # 9-10 of 10 tokens, 6 of them actuated on average).
        rows, columns = real.nonzero(as_tuple=True)  # (P,) (row, stream) pairs
        tokens = order[rows, columns]  # (P,)
        m = m[rows, :, columns].unsqueeze(2)  # (P, S+Q, 1, T, D)
        v_s = self.encode_actions(batch.support_actions[rows, :, :, tokens].unsqueeze(-1))  # (P, S, 1, T, D)
        k, v, mask = self.sigma.keys_values(m[:, :S], v_s, batch.support_valid[rows])
        actions = self.decode(self.sigma(m[:, S:], k, v, mask))  # (P, Q, T, 1)
        predicted = actions.new_zeros(batch.query_actions.shape)  # (B, Q, T, J)
        predicted[rows, :, :, tokens] = actions[..., 0]
        return predicted

    def forward(self, batch: EpisodeBatch) -> torch.Tensor:
        """Episodic meta-learning loss (paper Eq. 7): MSE over actuated tokens of valid query steps."""
        return bc_loss(self.predict(batch), batch.query_actions, batch.query_valid, batch.actuated)

