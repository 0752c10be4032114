"""Several MDEs of one (skill, model) answering as one (`./mde ensemble` makes them, artifacts.py
stores and loads them)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .network import LoadedNet


@dataclass
class Ensemble:
    """Several MDEs of one (skill, model), trained on the same data from different seeds: d_hat is
    their mean plus `kappa` times their spread (standard deviation), kappa chosen on validation
    bags (`./mde ensemble`): where the members disagree, the estimate is the more cautious.
    The members' layers are stacked once into arrays, so that all of them run as one batched
    matrix product per layer (a forward pass each through torch cost 4 to 5 times one)."""
    members: list[LoadedNet]
    kappa: float
    d_max: float
    layers: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)   # (K, in, out), (K, 1, out)
    x_mean: np.ndarray = field(default_factory=lambda: np.zeros(0))   # (K, 1, in)
    x_std: np.ndarray = field(default_factory=lambda: np.ones(0))
    y_mean: np.ndarray = field(default_factory=lambda: np.zeros(0))   # (K, 1)
    y_std: np.ndarray = field(default_factory=lambda: np.ones(0))

    def __post_init__(self) -> None:
        import torch
        linear = [[m for m in member.net if isinstance(m, torch.nn.Linear)] for member in self.members]
        self.layers = [(np.stack([ls[i].weight.detach().numpy().T for ls in linear]).astype(np.float32),
                        np.stack([ls[i].bias.detach().numpy()[None, :] for ls in linear]).astype(np.float32))
                       for i in range(len(linear[0]))]
        self.x_mean = np.stack([m.x_mean for m in self.members])[:, None, :]
        self.x_std = np.stack([m.x_std for m in self.members])[:, None, :]
        self.y_mean = np.array([m.y_mean for m in self.members])[:, None]
        self.y_std = np.array([m.y_std for m in self.members])[:, None]

    def members_forward(self, x: np.ndarray) -> np.ndarray:
        """Every member's d_hat before the clip at 0: (K, n)."""
        h = ((x[None] - self.x_mean) / self.x_std).astype(np.float32)
        for i, (w, b) in enumerate(self.layers):
            h = h @ w + b
            if i < len(self.layers) - 1:
                np.maximum(h, 0.0, out=h)
        return h[..., 0].astype(np.float64) * self.y_std + self.y_mean

    def forward(self, x: np.ndarray) -> np.ndarray:
        """d_hat of feature rows x (n, features), metres, before the clip at 0: the members' mean
        plus kappa times their standard deviation."""
        ys = self.members_forward(x)
        return ys.mean(axis=0) + self.kappa * ys.std(axis=0)
