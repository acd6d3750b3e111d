"""Running observation normalisation (updated while collecting, frozen for evaluation)."""

from __future__ import annotations

import numpy as np


class RunningMeanStd:
    """Mean and variance of a stream of vectors, merged batch by batch (Chan et al. 1979).

    For a batch of size m with mean mu_b and variance var_b merged into n samples:
    delta = mu_b - mu; mu' = mu + delta m / (n + m);
    M2' = var n + var_b m + delta^2 n m / (n + m); var' = M2' / (n + m).
    """

    def __init__(self, shape: tuple[int, ...], epsilon: float = 1e-4) -> None:
        self.mean = np.zeros(shape, dtype=np.float64)
        self.var = np.ones(shape, dtype=np.float64)
        self.count = float(epsilon)

    def update(self, batch: np.ndarray) -> None:
        batch = np.asarray(batch, dtype=np.float64)
        batch_mean, batch_var, m = batch.mean(axis=0), batch.var(axis=0), batch.shape[0]
        delta = batch_mean - self.mean
        total = self.count + m
        self.mean = self.mean + delta * m / total
        m2 = self.var * self.count + batch_var * m + delta**2 * self.count * m / total
        self.var = m2 / total
        self.count = total

    def normalize(self, obs: np.ndarray, clip: float) -> np.ndarray:
        return np.clip((obs - self.mean) / np.sqrt(self.var + 1e-8), -clip, clip).astype(np.float32)

    def state_dict(self) -> dict:
        return {"mean": self.mean.copy(), "var": self.var.copy(), "count": self.count}

    def load_state_dict(self, state: dict) -> None:
        self.mean = np.asarray(state["mean"], dtype=np.float64).copy()
        self.var = np.asarray(state["var"], dtype=np.float64).copy()
        self.count = float(state["count"])
