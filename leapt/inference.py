"""Causal inference networks: the feature at step t depends on steps 1..t only.

Each network offers ``forward(e [B, T, D]) -> [B, T, F]`` for training and
``init_state(B)`` / ``step(e_t [B, D], state) -> (f_t, state)`` for live inference; both compute the
same function (tested). ``out_dim`` is F.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn
from torch.nn.utils.rnn import pack_padded_sequence


class GRUInference(nn.Module):
    """A forward GRU: the state after step t summarises e_1..e_t."""

    def __init__(self, in_dim: int, hidden: int):
        super().__init__()
        self.gru = nn.GRU(in_dim, hidden, batch_first=True)
        self.out_dim = hidden

    def forward(self, e: Tensor) -> Tensor:
        out, _ = self.gru(e.float())
        return out

    def init_state(self, batch: int) -> Tensor:
        return torch.zeros(1, batch, self.out_dim)

    @staticmethod
    def select_state(state: Tensor, idx: Tensor) -> Tensor:
        """The states of streams ``idx`` (a stream may be taken several times)."""
        return state[:, idx]

    def step(self, e_t: Tensor, state: Tensor) -> tuple[Tensor, Tensor]:
        out, state = self.gru(e_t.float().unsqueeze(1), state)
        return out[:, 0], state


class TransformerInference(nn.Module):
    """A causal (masked) Transformer encoder with learned positions; live steps keep the window."""

    def __init__(self, in_dim: int, d_model: int, heads: int, layers: int, max_len: int):
        super().__init__()
        self.inp = nn.Linear(in_dim, d_model)
        self.pos = nn.Parameter(torch.randn(max_len, d_model) * 0.02)
        layer = nn.TransformerEncoderLayer(d_model, heads, 2 * d_model, dropout=0.0, batch_first=True, norm_first=True)
        self.enc = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)
        self.max_len = max_len
        self.out_dim = d_model

    def forward(self, e: Tensor) -> Tensor:
        T = e.shape[1]
        if T > self.max_len:
            raise ValueError(f"episode length {T} exceeds the transformer's max_len {self.max_len}")
        x = self.inp(e.float()) + self.pos[:T]
        mask = torch.triu(torch.full((T, T), float("-inf")), diagonal=1)  # no attention to the future
        return self.enc(x, mask=mask)

    def init_state(self, batch: int) -> Tensor:
        return torch.zeros(batch, 0, self.inp.in_features)

    @staticmethod
    def select_state(state: Tensor, idx: Tensor) -> Tensor:
        """The windows of streams ``idx``."""
        return state[idx]

    def step(self, e_t: Tensor, state: Tensor) -> tuple[Tensor, Tensor]:
        window = torch.cat([state, e_t.float().unsqueeze(1)], 1)
        return self.forward(window)[:, -1], window


class CausalBiGRU(nn.Module):
    """Baseline-S's "bi-GRU", made causal: at step t a forward GRU over 1..t and a backward GRU over
    the same window t..1 (it never sees t+1..T). Training runs all T windows at once, packed."""

    def __init__(self, in_dim: int, hidden: int):
        super().__init__()
        self.fwd = nn.GRU(in_dim, hidden, batch_first=True)
        self.bwd = nn.GRU(in_dim, hidden, batch_first=True)
        self.out_dim = 2 * hidden

    def _backward_last(self, windows: Tensor, lengths: Tensor) -> Tensor:
        """``windows [N, L, D]`` already reversed (newest first), valid up to ``lengths``."""
        packed = pack_padded_sequence(windows, lengths.cpu(), batch_first=True, enforce_sorted=False)
        _, h = self.bwd(packed)
        return h[0]

    def forward(self, e: Tensor) -> Tensor:
        e = e.float()
        B, T, D = e.shape
        f, _ = self.fwd(e)
        # window for step t (0-based): e_t, e_{t-1}, ..., e_0, then padding
        rev = torch.zeros(B, T, T, D)
        for t in range(T):
            rev[:, t, : t + 1] = e[:, : t + 1].flip(1)
        lengths = torch.arange(1, T + 1).repeat(B)
        b = self._backward_last(rev.reshape(B * T, T, D), lengths).reshape(B, T, -1)
        return torch.cat([f, b], -1)

    def init_state(self, batch: int) -> tuple[Tensor, Tensor]:
        return torch.zeros(1, batch, self.out_dim // 2), torch.zeros(batch, 0, self.fwd.input_size)

    @staticmethod
    def select_state(state: tuple[Tensor, Tensor], idx: Tensor) -> tuple[Tensor, Tensor]:
        """The forward state and window of streams ``idx``."""
        return state[0][:, idx], state[1][idx]

    def step(self, e_t: Tensor, state: tuple[Tensor, Tensor]) -> tuple[Tensor, tuple[Tensor, Tensor]]:
        h, window = state
        e_t = e_t.float()
        out, h = self.fwd(e_t.unsqueeze(1), h)
        window = torch.cat([window, e_t.unsqueeze(1)], 1)
        _, hb = self.bwd(window.flip(1))
        return torch.cat([out[:, 0], hb[0]], -1), (h, window)


def build_inference(kind: str, in_dim: int, hidden: int, heads: int, layers: int, max_len: int) -> nn.Module:
    """``kind`` is ``gru``, ``transformer`` or ``bigru``."""
    if kind == "gru":
        return GRUInference(in_dim, hidden)
    if kind == "transformer":
        return TransformerInference(in_dim, hidden, heads, layers, max_len)
    if kind == "bigru":
        return CausalBiGRU(in_dim, hidden // 2)
    raise ValueError(f"unknown inference network {kind!r}")
