"""The registry of a run's outputs: every variable's name, its quantity
(:mod:`porolines.scales`) and what it is, the one place from which the
:class:`porolines.solution.Solution`'s names, the result file's datasets
(:func:`stored_name`), export's columns, the case's ``output.fields``
and which scalars a run reports (:func:`scalar_names`) follow. How each
is computed from the solver's state is :func:`porolines.solution.scalar_of`
and :func:`porolines.solution.derived`.

Plain data, no numpy: the case (pydantic) imports it.
"""

# name -> (quantity, description)
SCALARS = {
    "time": ("time", "time since the start of the run"),
    "cavity radius": ("length", "radius a of the cavity (the piston's position)"),
    "cavity area": ("area", "cavity area pi a^2 (cylindrical cells)"),
    "cavity volume": ("volume", "cavity volume: 4/3 pi a^3 (spherical), A a (planar)"),
    "cavity velocity": ("velocity", "da/dt"),
    "injection pressure": ("stress", "fluid pressure at the wall, p(a)"),
    "injection rate": ("rate", "injection rate Q"),
    "piston load": ("stress", "load on the piston, P = p(a) - sigma(a) (total stress)"),
    "drainage rate": ("rate", "fluid volume rate leaving the cell at the rim"),
}
# what a piston's run reports in place of the fluid cavity's injection
PISTON_SCALARS = {"injection pressure": "piston load", "injection rate": "drainage rate"}
# radial fields, at the cell centres (shape (time, N)) but "r faces"
FIELDS = {
    "r": ("length", "radius of the cell centres"),
    "r faces": ("length", "radius of the cell faces, shape (time, N + 1)"),
    "porosity change": ("1", "phi = (phi_f - phi_f0)/(1 - phi_f0)"),
    "porosity": ("1", "porosity phi_f"),
    "stress": ("stress", "effective stress sigma'"),
    "pressure": ("stress", "fluid pressure, 0 at the rim"),
    "displacement": ("length", "radial solid displacement u_r"),
    "solid velocity": ("velocity", "radial solid velocity v_s"),
}
VARIABLES = {**SCALARS, **FIELDS}


def stored_name(name: str) -> str:
    """A variable's name in result files, CSV headers and ``output.fields``:
    "cavity radius" -> "cavity_radius" (the one rule)."""
    return name.replace(" ", "_")


def scalar_names(geometry, piston: str | None = None) -> list[str]:
    """The scalar outputs of a run in a geometry (:mod:`porolines.geometry`),
    with a fluid cavity (``piston`` None) or a piston at the wall (its load
    and the drainage in place of the injection's pressure and rate)."""
    sizes, instead = ("cavity area", "cavity volume"), PISTON_SCALARS.values()
    names = [name for name in SCALARS if name not in instead
             and (name not in sizes or name == geometry.size_name)]
    return [PISTON_SCALARS.get(name, name) for name in names] if piston else names
