"""The MDE network and its training: an MLP per skill and model (3 hidden layers of 32 units) on
standardised inputs and labels, and the asymmetric loss c1 max(0, d - d_hat)^2 + c2 max(0, d_hat - d)^2
with c1 > c2: underestimates cost more, since they make a precondition hold where the model is
wrong. torch is imported where it is used: importing the package costs no torch.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


def make_net(n_in: int, hidden: int = 32, layers: int = 3, dropout: float = 0.0):
    """The MLP: `layers` hidden layers of `hidden` units (ReLU), one output (standardised d)."""
    import torch
    mods: list = []
    width = n_in
    for _ in range(layers):
        mods += [torch.nn.Linear(width, hidden), torch.nn.ReLU()]
        if dropout > 0:
            mods.append(torch.nn.Dropout(dropout))
        width = hidden
    mods.append(torch.nn.Linear(width, 1))
    return torch.nn.Sequential(*mods)


def asymmetric_loss(d_hat, d, c1: float = 3.0, c2: float = 1.0):
    """c1 max(0, d - d_hat)^2 + c2 max(0, d_hat - d)^2, mean over the batch (c1 > c2 penalises
    underestimates, the errors that make a precondition hold where it should not)."""
    import torch
    under = torch.clamp(d - d_hat, min=0.0)
    over = torch.clamp(d_hat - d, min=0.0)
    return (c1 * under ** 2 + c2 * over ** 2).mean()


@dataclass
class TrainConfig:
    hidden: int = 32
    layers: int = 3
    dropout: float = 0.05
    c1: float = 3.0
    c2: float = 1.0
    lr: float = 3e-3
    weight_decay: float = 1e-4
    batch_size: int = 64
    max_epochs: int = 600
    patience: int = 60
    val_fraction: float = 0.2
    noise_copies: int = 2        # Gaussian input-noise copies of each training row (authors' augmentation)
    noise_std: float = 0.05      # in standardised units
    seed: int = 0
    # refining given MDEs with new data (./mde train --init): the given weights and scalers are the
    # start, the learning rate this fraction of lr (large steps would forget what the weights know)
    refine_lr_scale: float = 0.3


@dataclass
class TrainedNet:
    skill: str
    model: str
    net: Any
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: float
    y_std: float
    n_train: int = 0
    n_val: int = 0
    epochs: int = 0
    val_loss: float = float('nan')


@dataclass
class LoadedNet:
    """One MDE as artifacts hold it: its network, the scalers of its inputs and of its label, and
    its d_max (`train_net(init=...)` refines one)."""
    net: Any
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: float
    y_std: float
    d_max: float

    def forward(self, x: np.ndarray) -> np.ndarray:
        """d_hat of feature rows x (n, features), metres, before the clip at 0."""
        import torch
        xs = torch.from_numpy(((x - self.x_mean) / self.x_std).astype(np.float32))
        y = self.net(xs).squeeze(1).numpy().astype(np.float64)
        return y * self.y_std + self.y_mean


def train_net(skill: str, model: str, x: np.ndarray, d: np.ndarray, cfg: TrainConfig, *,
              init: LoadedNet | None = None) -> TrainedNet:
    """One MDE: standardised inputs and labels, a validation split for early stopping, Adam.
    `init`: refine a given MDE (its weights and scalers are the start; the validation loss of the
    given net is the one to beat, so refining never returns a net worse on the new data's split)."""
    import torch
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    n = len(x)
    order = rng.permutation(n)
    n_val = max(1, int(round(cfg.val_fraction * n))) if n >= 5 else 0
    val, tr = order[:n_val], order[n_val:]
    if init is not None:
        x_mean, x_std, y_mean, y_std = init.x_mean.astype(np.float64), init.x_std.astype(np.float64), init.y_mean, init.y_std
    else:
        x_mean = x[tr].mean(axis=0)
        x_std = np.maximum(x[tr].std(axis=0), 1e-6)
        y_mean = float(d[tr].mean())
        y_std = float(max(d[tr].std(), 1e-4))
    xs = (x - x_mean) / x_std
    ys = (d - y_mean) / y_std
    xt = [xs[tr]] + [xs[tr] + rng.normal(0.0, cfg.noise_std, xs[tr].shape) for _ in range(cfg.noise_copies)]
    xt = torch.tensor(np.concatenate(xt), dtype=torch.float32)
    yt = torch.tensor(np.tile(ys[tr], cfg.noise_copies + 1), dtype=torch.float32)
    xv = torch.tensor(xs[val], dtype=torch.float32)
    yv = torch.tensor(ys[val], dtype=torch.float32)
    lr = cfg.lr
    if init is None:
        net = make_net(x.shape[1], cfg.hidden, cfg.layers, cfg.dropout)
    else:   # the given net's own layout (no dropout layers: as loaded), a copy of its weights
        import copy
        net = copy.deepcopy(init.net)
        lr = cfg.lr * cfg.refine_lr_scale
    opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=cfg.weight_decay)
    best, best_state, best_epoch, epoch = math.inf, None, 0, 0
    if init is not None and n_val:
        net.eval()
        with torch.no_grad():
            best = float(asymmetric_loss(net(xv).squeeze(1), yv, cfg.c1, cfg.c2))
        best_state = {k: v.clone() for k, v in net.state_dict().items()}
    g = torch.Generator().manual_seed(cfg.seed)
    for epoch in range(cfg.max_epochs):
        net.train()
        perm = torch.randperm(len(xt), generator=g)
        for k in range(0, len(xt), cfg.batch_size):
            b = perm[k:k + cfg.batch_size]
            opt.zero_grad()
            loss = asymmetric_loss(net(xt[b]).squeeze(1), yt[b], cfg.c1, cfg.c2)
            loss.backward()
            opt.step()
        net.eval()
        with torch.no_grad():
            vl = float(asymmetric_loss(net(xv).squeeze(1), yv, cfg.c1, cfg.c2)) if n_val else float(loss)
        if vl < best - 1e-6:
            best, best_epoch = vl, epoch
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
        elif epoch - best_epoch >= cfg.patience:
            break
    if best_state is not None:
        net.load_state_dict(best_state)
    net.eval()
    return TrainedNet(skill, model, net, x_mean, x_std, y_mean, y_std, len(tr), n_val, epoch + 1, best)

