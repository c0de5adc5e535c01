"""Disturbance sources as slaves: a wind gust on the platform, motor-speed measurement noise
(seeded), a torque disturbance at the motors."""

from __future__ import annotations

import numpy as np

from cosim.engine.slave import PySlave

__all__ = ["Gust", "SpeedNoise", "TorqueDisturbance"]


class Gust(PySlave):
    """A "1 - cos" gust force on the platform: F = F_max (1 - cos(2 pi (t - t0)/T)) / 2 on
    [t0, t0 + T] along ``direction``; outputs ``F[k]`` (N)."""

    def __init__(self, amplitude: float, start: float = 8.0, duration: float = 2.0,
                 direction: tuple[float, float, float] = (1.0, 0.0, 0.0)) -> None:
        super().__init__(outputs={f"F[{k}]": (0.0, "N") for k in (1, 2, 3)}, feedthrough=False)
        d = np.asarray(direction, dtype=float)
        if not (np.linalg.norm(d) > 0 and duration > 0):
            raise ValueError("a gust needs a non-zero direction and a positive duration")
        self.direction, self.amplitude = d / np.linalg.norm(d), float(amplitude)
        self.start, self.duration = float(start), float(duration)

    def force(self, t: float) -> np.ndarray:
        """Gust force at time t (N)."""
        s = (t - self.start) / self.duration
        if not 0.0 <= s <= 1.0:
            return np.zeros(3)
        return self.amplitude * 0.5 * (1 - np.cos(2 * np.pi * s)) * self.direction

    def step(self, t: float, h: float) -> dict[str, float]:
        return {f"F[{k + 1}]": float(v) for k, v in enumerate(self.force(t + h))}


class SpeedNoise(PySlave):
    """Adds zero-mean Gaussian noise of standard deviation ``sigma`` (rad/s) to the measured
    motor speeds: inputs ``omega_in[i]``, outputs ``omega[i]`` (seeded, reproducible)."""

    def __init__(self, sigma: float, seed: int = 0) -> None:
        if sigma < 0:
            raise ValueError(f"noise sigma {sigma} rad/s must be >= 0")
        super().__init__({f"omega_in[{i}]": (0.0, "rad/s") for i in range(1, 5)},
                         {f"omega[{i}]": (0.0, "rad/s") for i in range(1, 5)})
        self.sigma, self.seed = float(sigma), seed

    def setup(self, start_time: float) -> None:
        self.rng = np.random.default_rng(self.seed)

    def step(self, t: float, h: float) -> dict[str, float]:
        noise = self.rng.normal(0.0, self.sigma, 4) if self.sigma else np.zeros(4)
        return {f"omega[{i + 1}]": float(self.values[f"omega_in[{i + 1}]"] + noise[i])
                for i in range(4)}

    def save(self) -> object:
        return self.rng.bit_generator.state

    def restore(self, state: object) -> None:
        self.rng.bit_generator.state = state


class TorqueDisturbance(PySlave):
    """Adds a torque disturbance at the motors: ``tau[i] = tau_in[i] + d_i(t)`` with a step of
    ``amplitude`` (N m, per motor) from ``start`` on."""

    def __init__(self, amplitude: tuple[float, float, float, float] | float = 0.0,
                 start: float = 5.0) -> None:
        super().__init__({f"tau_in[{i}]": (0.0, "N.m") for i in range(1, 5)},
                         {f"tau[{i}]": (0.0, "N.m") for i in range(1, 5)})
        self.amplitude = np.broadcast_to(np.asarray(amplitude, dtype=float), (4,)).copy()
        self.start = float(start)

    def step(self, t: float, h: float) -> dict[str, float]:
        d = self.amplitude if t >= self.start else np.zeros(4)
        return {f"tau[{i + 1}]": float(self.values[f"tau_in[{i + 1}]"] + d[i])
                for i in range(4)}
