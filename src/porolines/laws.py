"""The interface between the core and a constitutive (stress) law.

The core never names a law: it asks one, through this interface, for the
effective stress from the porosity change and its material rate, and for the
inverse of the elastic part (the steady state needs it). Laws are plugins,
registered through :mod:`porolines.hookspecs`.
"""

from typing import ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict


class NoParameters(BaseModel):
    """Parameters of a law that has none."""

    model_config = ConfigDict(extra="forbid")


class StressLaw:
    """Base class of stress laws; dimensionless throughout.

    Subclasses set ``name`` and, if they take parameters, ``Parameters`` (a
    pydantic model with ``extra="forbid"``). A law with a rate-dependent part
    sets ``viscous = True``; it then receives the case's dimensionless
    viscosity ``beta = eta k / (mu b^2)``.

    Arrays are shaped ``(N,)`` (one value per cell): ``phi`` is the
    normalised porosity change (<= 0 in compaction), ``rate`` its material
    rate Dphi/Dt in units of 1/T_pe, stresses are in units of K.
    """

    name: ClassVar[str]
    Parameters: ClassVar[type[BaseModel]] = NoParameters
    viscous: ClassVar[bool] = False

    def __init__(self, parameters: BaseModel, beta: float = 0.0):
        self.parameters = parameters
        self.beta = beta

    def elastic(self, phi: np.ndarray) -> np.ndarray:
        """Elastic stress f(phi), shape of ``phi``; f(0) = 0, f increasing."""
        raise NotImplementedError

    def elastic_inverse(self, sigma: np.ndarray) -> np.ndarray:
        """The phi with f(phi) = sigma, shape of ``sigma``."""
        raise NotImplementedError

    def stress(self, phi: np.ndarray, rate: np.ndarray) -> np.ndarray:
        """Effective stress from phi and Dphi/Dt; purely elastic by default."""
        return self.elastic(phi)

    def describe(self) -> str:
        """A one-line description with the parameter values, for logs."""
        values = ", ".join(f"{k}={v!r}" for k, v in self.parameters)
        return f"{self.name}({values})" if values else self.name
