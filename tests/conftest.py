"""Shared fixtures: bound Kepler orbits of any shape, size and orientation."""

from __future__ import annotations

import signal

import numpy as np
from hypothesis import settings

settings.register_profile("ci", max_examples=12, deadline=None, derandomize=True)
settings.register_profile("dev", max_examples=12, deadline=None)
settings.load_profile("ci")

# The Ctrl-C tests send SIGINT to child processes. A suite started in the background of a
# non-interactive shell (`cmd &`, as some CI runners and `nohup` do) inherits SIGINT
# ignored, and so would every child, which then never sees the signal. Taking it back
# here gives the children the default disposition, as an interactive run has.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def rotation(inclination: float, raan: float, arg_peri: float) -> np.ndarray:
    """R_z(raan) R_x(inclination) R_z(arg_peri): orbital plane → space."""

    def rz(a: float) -> np.ndarray:
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    c, s = np.cos(inclination), np.sin(inclination)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return rz(raan) @ rx @ rz(arg_peri)


def kepler_state(
    gm: float = 1.0,
    a: float = 1.0,
    e: float = 0.0,
    inclination: float = 0.0,
    raan: float = 0.0,
    arg_peri: float = 0.0,
    true_anomaly: float = 0.0,
) -> np.ndarray:
    """The state [r, v] of a bound orbit with these elements."""
    p = a * (1.0 - e * e)
    r = p / (1.0 + e * np.cos(true_anomaly))
    pos = r * np.array([np.cos(true_anomaly), np.sin(true_anomaly), 0.0])
    vel = np.sqrt(gm / p) * np.array([-np.sin(true_anomaly), e + np.cos(true_anomaly), 0.0])
    rot = rotation(inclination, raan, arg_peri)
    return np.concatenate([rot @ pos, rot @ vel])


def period(gm: float, a: float) -> float:
    return float(2 * np.pi * np.sqrt(a**3 / gm))
