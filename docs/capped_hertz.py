"""A Hertzian law whose stress magnitude saturates at a cap.

The worked example of docs/writing-a-stress-law.md: a single-file plugin
that a case loads with ``plugins: [capped_hertz.py]``.
"""

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

import porolines


class CappedHertzParameters(BaseModel):
    model_config = ConfigDict(extra="forbid")

    cap: float = Field(gt=0, description="largest |stress|, in units of K")


class CappedHertz(porolines.StressLaw):
    """f(phi) = c tanh(h(phi) / c) with h = phi |phi|^(1/2) and c the cap:
    Hertzian for |h| << c, never beyond c, smooth and increasing."""

    name = "capped-hertz"
    Parameters = CappedHertzParameters

    def elastic(self, phi):
        cap = self.parameters.cap
        return cap * np.tanh(phi * np.sqrt(np.abs(phi)) / cap)

    def elastic_inverse(self, sigma):
        cap = self.parameters.cap
        h = cap * np.arctanh(np.clip(sigma / cap, -1 + 1e-16, 1 - 1e-16))
        return np.sign(h) * np.abs(h) ** (2 / 3)



@porolines.hookimpl
def porolines_register_laws(register):
    register(CappedHertz)
