"""Synthetic cavity areas of one q16 cycle made by the independent solvers
(tests/lagrangian.py for Kelvin-Voigt, tests/hysteresis_reference.py for the
hysteretic law), never by porolines: for the tests and the benchmark of the
law comparison (issue 25).

The cycle is cases/q16.yaml's with one cycle: 135 s of injection at 16
mL/min, 135 s of relaxation, in a cell of b = 105.25 mm, h = 1.44 mm, a
port of 1.25 mm, mu = 0.012 Pa s, Hertzian elasticity. Its dimensionless
numbers are made here by hand from the paper's definitions: T_pe = mu b^2 /
(K k), beta = eta k / (mu b^2), alpha = mu Q / (2 pi h K k), a0 = a_port /
b; the area is pi a^2 b^2.
"""

import math

import numpy as np

import hysteresis_reference
import lagrangian

B, GAP, PORT, MU = 0.10525, 1.44e-3, 1.25e-3, 0.012  # m, m, m, Pa s (cases/q16.yaml)
RATE, INJECTION, RELAXATION = 16e-6 / 60, 135.0, 135.0  # m^3/s, s, s
TIMES = np.arange(1.0, 270.0, 2.0)  # s: 135 points, odd seconds (porolines' outputs)
CELLS = 200  # the reference's nodes: 1e-5 of the area from its limit (at 100: 1e-4)


def areas(kk: float, etak: float, unloading: float = 1.0, times=TIMES, rate: float = RATE,
          injection: float = INJECTION, relaxation: float = RELAXATION) -> np.ndarray:
    """The cavity's area (m^2) at ``times`` (s), shape (len(times),), for K k
    (Pa m^2) and eta k (Pa s m^2): Kelvin-Voigt by tests/lagrangian.py when
    ``unloading`` is 1, else the hysteretic law by tests/hysteresis_reference.py;
    ``rate`` (m^3/s) injected for ``injection`` s, then ``relaxation`` s."""
    t_pe = MU * B**2 / kk
    beta, alpha, a0 = etak / (MU * B**2), MU * rate / (2 * math.pi * GAP * kk), PORT / B
    phases = [(alpha, injection / t_pe), (0.0, relaxation / t_pe)]
    scaled = np.asarray(times) / t_pe
    if unloading == 1.0:
        radius = lagrangian.cavity_radius(CELLS, a0, hysteresis_reference.hertz, beta, phases,
                                          scaled)
    else:
        radius = hysteresis_reference.cavity_radius(CELLS, a0, beta, unloading, phases, scaled,
                                                    rtol=1e-9)
    return math.pi * (radius * B) ** 2


def noisy(clean: np.ndarray, noise: float, seed: int) -> np.ndarray:
    """``clean`` plus Gaussian noise of ``noise`` times its largest value."""
    return clean + np.random.default_rng(seed).normal(0.0, noise * clean.max(), clean.size)


def write(path, clean: np.ndarray, noise: float, seed: int, times=TIMES):
    """A data file of ``clean`` areas (m^2, at ``times``) with noise (see
    :func:`noisy`), marked synthetic; its path."""
    from porolines.experiments import write_data

    return write_data(path, times, noisy(clean, noise, seed),
                      [f"SYNTHETIC data from an independent solver, {noise:g} noise, seed {seed}"])
