"""Physical limits of the model: zero porosity and a cavity at the rim.

The porosity phi_f = phi_f0 + (1 - phi_f0) phi cannot fall below zero, so
phi >= -phi_f0 / (1 - phi_f0); and the cavity cannot reach the rim, r = b.
The steady state tells, before any transient run, whether a rate would take
the packing there; the transient run stops if it gets there.
"""

import math

import numpy as np
from scipy.optimize import brentq

from .errors import SteadyStateError
from .steady import steady_cavity, steady_profile, steady_under_load

RIM = 0.999  # a / b at which a run stops: the Landau map degenerates at a = b


def zero_porosity(porosity: float) -> float:
    """The porosity change phi at which the porosity phi_f vanishes."""
    return -porosity / (1 - porosity)


def reachable_stress(params, law=None, permeability=None) -> float:
    """The largest compressive stress (units of K) the runs of a case's
    :class:`porolines.case.Parameters` reach: that of the fluid at the
    largest rate flowing from the port to the rim through the undeformed
    packing, alpha g(1; a0) (alpha ln(1/a0) in the paper's cell), which a
    cavity that opens lowers, or the largest pressure held (1e-6 without
    either). With ``law`` and a ``permeability`` that falls with
    compaction, the steady stress at the rim with the cavity held at a0
    where it is larger."""
    a0, geometry = params.a0, params.geometry
    alpha = max((p.alpha for p in params.phases if p.pressure is None), default=0.0)
    held = max((p.pressure for p in params.phases if p.pressure is not None), default=0.0)
    stress = max(alpha * float(geometry.potential(1.0, a0)), held, 1e-6)
    if law is None or permeability is None or permeability.constant or alpha == 0:
        return stress
    try:
        rim = float(steady_profile(law, permeability, alpha, a0, geometry)(1.0)[0])
    except SteadyStateError:  # k -> 0 on the way: the steady state warns of it
        return stress
    return max(stress, -rim)


def _compacts_through(law, permeability, alpha, a0, phi_zero, geometry) -> bool:
    """Whether the steady state at alpha compacts the rim to zero porosity
    (or has no cavity inside the cell)."""
    try:
        ss = steady_cavity(law, alpha, a0, permeability, geometry)
    except SteadyStateError:
        return True
    return float(ss.phi(np.array([1.0]))[0]) <= phi_zero


def steady_warnings(sim) -> list[str]:
    """One message for each injection rate of a
    :class:`porolines.simulation.Simulation` whose steady state is beyond a
    physical limit, with the largest rate this packing bears."""
    law, permeability, a0 = sim.law, sim.permeability, sim.parameters.a0
    geometry = sim.parameters.geometry
    porosity = sim.scales.porosity
    phi_zero = zero_porosity(porosity) if porosity is not None else -math.inf
    messages = _pressure_warnings(sim, phi_zero)
    for rate in sim.rates:
        alpha = sim.alpha(rate)
        said = sim.scales.format("rate", alpha)
        try:
            ss = sim.steady_state(rate)
        except SteadyStateError:
            messages.append(f"{said} would open the cavity to the rim: no steady state inside the cell")
            continue
        if ss.cavity_radius >= RIM:
            messages.append(f"{said} would open the cavity to the rim: its steady radius is "
                            f"{ss.cavity_radius:.6g} b (a run stops at {RIM} b)")
            continue
        if float(ss.phi(np.array([1.0]))[0]) > phi_zero:
            continue
        try:
            r_zero = brentq(lambda r: float(ss.phi(np.array([r]))[0]) - phi_zero,
                            ss.cavity_radius, 1.0, xtol=1e-12)
            highest = brentq(lambda a: float(_compacts_through(law, permeability, a, a0,
                                                               phi_zero, geometry)) - 0.5,
                             1e-12, alpha, xtol=1e-10 * alpha)
        except (ValueError, RuntimeError):
            messages.append(f"{said} would compact the packing to zero porosity")
            continue
        packing = (f" with K k = {sim.case.packing.modulus_permeability:.4g} Pa m^2"
                   if sim.case.physical else "")
        messages.append(f"{said}{packing} would compact the packing to zero porosity at "
                        f"r = {sim.scales.format('length', r_zero)}; the largest rate this "
                        f"packing bears is about {sim.scales.format('rate', highest)}")
    return messages


def _pressure_warnings(sim, phi_zero: float) -> list[str]:
    """One message for each held pressure that compacts the packing to zero
    porosity: at steady state sigma(b) = -P, the most compressive stress, so
    P must stay below -f(phi_zero) (in units of K) whatever the geometry."""
    if not math.isfinite(phi_zero) or not sim.pressures:
        return []
    bearable = -float(sim.law.elastic(np.array([phi_zero]))[0])
    held = (sim.scales.to_model("stress", p) for p in sim.pressures)
    return [f"{sim.scales.format('stress', p)} would compact the packing to zero "
            f"porosity at the rim; the largest pressure this packing bears is about "
            f"{sim.scales.format('stress', bearable)}"
            for p in held if p >= bearable]


def piston_errors(case, law, permeability=None) -> list[str]:
    """What a piston's schedule asks that no packing gives, for a case and
    its laws: a load beyond what the packing bears (at rest sigma = -P
    everywhere, so -P must stay above f(phi_zero), and the rest state's
    wall must lie inside the cell), or velocities that drive the piston
    through the rim (or the port's centre): the wall's position is known
    exactly through the phases that hold a velocity from the start, a =
    a0 + sum V T. One line each, starting with the phase's field."""
    params = case.parameters()
    if params.piston is None:
        return []
    scales, count = params.scales, len(case.schedule.phases)
    phi_zero = zero_porosity(scales.porosity) if scales.porosity is not None else -math.inf
    bearable = -float(law.elastic(np.array([phi_zero]))[0]) if math.isfinite(phi_zero) \
        else math.inf
    messages, a = [], params.a0
    for k, spec in enumerate(params.phases):
        field = f"schedule.phases.{k % count}.{spec.control}"
        if spec.control == "load":
            a = None  # where a load takes the wall, the run finds
            if spec.pressure >= bearable:
                messages.append(f"{field}: {scales.format('stress', spec.pressure)} would "
                                "compact the packing to zero porosity; the largest load it bears "
                                f"is about {scales.format('stress', bearable)}")
                continue
            try:
                steady_under_load(law, spec.pressure, params.a0, permeability, params.geometry)
            except SteadyStateError as exc:
                messages.append(f"{field}: {exc}")
            continue
        if a is None:
            continue
        a += spec.velocity * spec.duration
        if not 0 < a < RIM:
            where = "through the rim" if a >= RIM else "through the port's centre"
            messages.append(f"{field}: the piston would be driven {where}: it would reach r = "
                            f"{scales.format('length', a)} by the end of phase '{spec.name}' "
                            f"(a run stops at {RIM} b)")
            a = None
    return list(dict.fromkeys(messages))
