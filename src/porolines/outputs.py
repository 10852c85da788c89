"""The registry of a run's outputs: one :class:`Output` entry per variable
(its name, quantity, shape, which runs have it and how it is computed
from the solver's state), the one place from which the
:class:`porolines.solution.Solution`'s names and values, the result
file's datasets (:func:`stored_name`), export's columns, the case's
``output.fields`` and which scalars a run reports (:func:`scalar_names`)
follow. Adding an output is adding an entry to ``OUTPUTS``.

Values are computed dimensionless, from a
:class:`porolines.solution.History` (scalars) or a
:class:`porolines.residual.State` (fields), and turned into result units
by :func:`scalar` and :func:`field`, which the solution and the result
writer both call.
"""

from typing import Callable, NamedTuple

import numpy as np


def _always(geometry, piston) -> bool:
    return True


class Output(NamedTuple):
    """One output variable (a tuple whose first two items are its quantity
    and description, as the registry's entries were).

    ``quantity``: its quantity (:mod:`porolines.scales`); ``description``:
    what it is; ``shape``: the dimensions after time (none for a scalar,
    ("cell",) for a field at the cell centres, ("face",) at the faces), as
    result files name them; ``compute``: how it is made, in the model's
    units: a scalar's ``compute(history, kinematics, rows)``, shape (rows,),
    from the History's outputs ``rows`` (a slice) without deriving any
    field; a field's ``compute(state, scales)`` from a State (any leading
    dimensions) and the run's Scales; None for the time (the run's clock).
    ``when(geometry, piston)``: whether a run in that geometry (with a
    piston at the wall, or None) has this scalar; ``needs``: the scale (an
    attribute of :class:`porolines.scales.Scales`) without which a field
    cannot be made (the porosity: the relaxed porosity phi_f0); ``exported``:
    whether a scalar is a column of the exported time series
    (:func:`porolines.export.series`)."""

    quantity: str
    description: str
    compute: Callable | None = None
    shape: tuple[str, ...] = ()
    when: Callable = _always
    needs: str | None = None
    exported: bool = True

    def width(self, cells: int) -> int:
        """Its values per output on a grid of ``cells`` cells."""
        return {(): 1, ("cell",): cells, ("face",): cells + 1}[self.shape]

    def available(self, scales) -> bool:
        """Whether a run with ``scales`` can make this output."""
        return self.needs is None or getattr(scales, self.needs) is not None


# scalars, from a History ---------------------------------------------------

def _radius(history, kinematics, rows):
    """a from the cavity's measure alone (a deferred history needs no more)."""
    return kinematics.radius(history.measure(rows)[:, None])


def _size(history, kinematics, rows):
    return kinematics.geometry.size(_radius(history, kinematics, rows))


def _rate(history, kinematics, rows):
    return np.asarray(history.alpha[rows], dtype=float)


def _last(history, kinematics, rows):
    """sigma_{N-1} and A of outputs ``rows``, and the cavity radius a."""
    last = np.asarray(history.y[rows, -2:])
    return last, kinematics.radius(last)


def _velocity(history, kinematics, rows):
    _, a = _last(history, kinematics, rows)
    return kinematics.radius_rate(a, np.asarray(history.area_rate[rows]))


def _wall_pressure(history, kinematics, rows):
    """-sigma(b): the injection pressure p(a), or a piston's load."""
    alpha = _rate(history, kinematics, rows)
    last, a = _last(history, kinematics, rows)
    rim_gradient = -alpha if history.kappa is None else \
        -alpha / np.asarray(history.kappa[rows, -1])
    return -rim_stress(last[:, 0], rim_gradient, a, kinematics.grid.centres[-1],
                       kinematics.geometry)


def rim_stress(sigma_last, rim_gradient, a, xi_last, geometry):
    """sigma at the rim, extrapolated from the last cell (stress
    ``sigma_last`` at xi = ``xi_last``, for cavity radii a) with the rim's flux
    r^(d-1) d(sigma)/dr = -alpha / (k/k0) (``rim_gradient``), uniform
    between them as the model's last face has it
    (:func:`porolines.residual.rim_conductance`): the injection pressure is
    p(a) = 0 - sigma(1) (p(1) = 0). Shapes broadcast."""
    from .residual import rim_conductance

    return sigma_last + rim_gradient / rim_conductance(geometry, a, xi_last)


def _fluid(geometry, piston) -> bool:
    return not piston


def _piston(geometry, piston) -> bool:
    return bool(piston)


# fields, from a State ------------------------------------------------------

def _pressure(state, scales):
    rim = rim_stress(state.sigma[..., -1], state.gradient[..., -1], state.a,
                     state.xi_centres[-1], state.geometry)
    return state.sigma - rim[..., None]


def _displacement(state, scales):
    return state.geometry.displacement(state.r_centres, _integral_at_centres(state))


def _integral_at_centres(f) -> np.ndarray:
    """I(rho_i) = -integral_{rho_i}^1 s^(d-1) phi ds with phi piecewise constant."""
    cell = f.phi * f.volumes
    beyond = np.concatenate([np.cumsum(cell[..., ::-1], axis=-1)[..., ::-1][..., 1:],
                             np.zeros(cell.shape[:-1] + (1,))], axis=-1)
    measure = f.geometry.inner_volume
    return -(beyond + f.phi * (measure(f.r_faces[..., 1:]) - measure(f.r_centres)))


def _solid_velocity(state, scales):
    """v_s at the centres, interpolated linearly between the faces."""
    rho, v, r_f = state.r_centres, state.velocity, state.r_faces
    w = (rho - r_f[..., :-1]) / (r_f[..., 1:] - r_f[..., :-1])
    return v[..., :-1] + w * (v[..., 1:] - v[..., :-1])


CELL, FACE = ("cell",), ("face",)
OUTPUTS = {
    "time": Output("time", "time since the start of the run"),
    "cavity radius": Output("length", "radius a of the cavity (the piston's position)",
                            _radius),
    "cavity area": Output("area", "cavity area pi a^2 (cylindrical cells)", _size,
                          when=lambda geometry, piston: geometry.measure == "area"),
    "cavity volume": Output("volume", "cavity volume: 4/3 pi a^3 (spherical), A a (planar)",
                            _size, when=lambda geometry, piston: geometry.measure == "volume"),
    "cavity velocity": Output("velocity", "da/dt", _velocity, exported=False),
    "injection pressure": Output("stress", "fluid pressure at the wall, p(a)", _wall_pressure,
                                 when=_fluid),
    "injection rate": Output("rate", "injection rate Q", _rate, when=_fluid),
    "piston load": Output("stress", "load on the piston, P = p(a) - sigma(a) (total stress)",
                          _wall_pressure, when=_piston),
    "drainage rate": Output("rate", "fluid volume rate leaving the cell at the rim", _rate,
                            when=_piston),
    # radial fields
    "r": Output("length", "radius of the cell centres", lambda s, scales: s.r_centres, CELL),
    "r faces": Output("length", "radius of the cell faces, shape (time, N + 1)",
                      lambda s, scales: s.r_faces, FACE),
    "porosity change": Output("1", "phi = (phi_f - phi_f0)/(1 - phi_f0)",
                              lambda s, scales: s.phi, CELL),
    "porosity": Output("1", "porosity phi_f", lambda s, scales: scales.porosity_of(s.phi), CELL,
                       needs="porosity"),
    "stress": Output("stress", "effective stress sigma'", lambda s, scales: s.sigma, CELL),
    "pressure": Output("stress", "fluid pressure, 0 at the rim", _pressure, CELL),
    "displacement": Output("length", "radial solid displacement u_r", _displacement, CELL),
    "solid velocity": Output("velocity", "radial solid velocity v_s", _solid_velocity, CELL),
}
SCALARS = {name: output for name, output in OUTPUTS.items() if not output.shape}
FIELDS = {name: output for name, output in OUTPUTS.items() if output.shape}
VARIABLES = OUTPUTS


def stored_name(name: str) -> str:
    """A variable's name in result files, CSV headers and ``output.fields``:
    "cavity radius" -> "cavity_radius" (the one rule)."""
    return name.replace(" ", "_")


def scalar_names(geometry, piston: str | None = None) -> list[str]:
    """The scalar outputs of a run in a geometry (:mod:`porolines.geometry`),
    with a fluid cavity (``piston`` None) or a piston at the wall (its load
    and the drainage in place of the injection's pressure and rate)."""
    return [name for name, output in SCALARS.items() if output.when(geometry, piston)]


def field_names(scales) -> list[str]:
    """The fields a run with ``scales`` can make (the porosity needs phi_f0)."""
    return [name for name, output in FIELDS.items() if output.available(scales)]


def scalar(name: str, history, kinematics, scales, rows=slice(None)) -> np.ndarray:
    """Scalar output ``name`` (not time) of outputs ``rows`` (a slice) of a
    History on ``kinematics``, in result units (``scales``), shape (rows,)."""
    output = SCALARS[name]
    return scales.from_model(output.quantity, output.compute(history, kinematics, rows))


def field(name: str, state, scales) -> np.ndarray:
    """Field ``name`` of a State, in result units (``scales``)."""
    output = FIELDS[name]
    return scales.from_model(output.quantity, output.compute(state, scales))
