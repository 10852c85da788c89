"""Kelvin-Voigt: any elastic law plus a linear viscous stress beta Dphi/Dt."""

from pydantic import BaseModel, ConfigDict

from porolines import StressLaw, create_law, hookimpl


class KelvinVoigtParameters(BaseModel):
    model_config = ConfigDict(extra="forbid", use_attribute_docstrings=True)

    elastic: str = "hertz"
    """Name of the registered law that gives the elastic part f(phi)."""
    elastic_parameters: dict = {}
    """Parameters of that elastic law."""


class KelvinVoigt(StressLaw):
    """sigma = f(phi) + beta Dphi/Dt: the paper's law (eq. B7) with f Hertzian."""

    name = "kelvin-voigt"
    Parameters = KelvinVoigtParameters
    rate_dependent = True

    def __init__(self, parameters, beta=0.0):
        super().__init__(parameters, beta)
        self.spring = create_law(parameters.elastic, parameters.elastic_parameters)

    def elastic(self, phi):
        return self.spring.elastic(phi)

    def elastic_inverse(self, sigma):
        return self.spring.elastic_inverse(sigma)

    def elastic_derivative(self, phi):
        return self.spring.elastic_derivative(phi)

    def viscous(self, phi, rate):
        return self.beta * rate


@hookimpl
def porolines_register_laws(register):
    register(KelvinVoigt)
