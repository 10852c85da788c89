"""Units of the dimensionless variables: the one place that turns them into
SI values, the units written into result files, and the units shown to
people (mm, mm^2, mL/min).

The model is solved in units of b (lengths), T_pe (times), K (stresses)
and alpha (injection rates). A physical case knows b, T_pe and the rate per
unit alpha, and K if it gives the bulk modulus; a dimensionless case knows
none of them.
"""

import re
from dataclasses import dataclass, replace

SI = {"length": "m", "area": "m^2", "volume": "m^3", "time": "s", "velocity": "m/s",
      "stress": "Pa", "rate": "m^3/s", "1": "1"}
DIMENSIONLESS = {"length": "b", "area": "b^2", "volume": "b^3", "time": "T_pe",
                 "velocity": "b/T_pe", "stress": "K", "rate": "alpha", "1": "1"}
# the model's unit of volume where it is not b^3 (the planar cell's is A b)
VOLUME_UNIT = {"planar": "A b", "cylindrical": "h b^2"}
# the model's unit of each quantity in words: a value stored with units "1"
# says in its long_name what it is divided by ("injection pressure / bulk
# modulus K"), since no unit string may say it ("K" parses as kelvin)
IN_WORDS = {"length": "{} / b", "area": "{} / b^2", "volume": "{} / b^3", "time": "{} / T_pe",
            "velocity": "{} / (b / T_pe)", "stress": "{} / bulk modulus K",
            "rate": "{}, as alpha (dimensionless)", "1": "{}"}
# what a phase may hold -> its quantity: a fluid-driven cell holds a rate or
# a pressure, a piston a load or a velocity (porolines.case.Phase)
HELD = {"rate": "rate", "pressure": "stress", "load": "stress", "wall_velocity": "velocity"}
# SI unit -> (factor, unit) in which people read it
DISPLAY = {"m": (1e3, "mm"), "m^2": (1e6, "mm^2"), "m^3": (1e6, "mL"), "m/s": (1e3, "mm/s"),
           "m^3/s": (6e7, "mL/min"), "s": (1.0, "s"), "Pa": (1.0, "Pa"), "1": (1.0, "1")}
# a rate as a case gives it: a plain number, then its unit ('3.3 L/min')
GIVEN_RATE = re.compile(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*(\S.*?)\s*$")


@dataclass(frozen=True)
class Scales:
    """Units of the dimensionless variables; ``None`` where unknown."""

    length: float | None  # b, m
    time: float | None  # T_pe, s
    stress: float | None  # K, Pa
    porosity: float | None  # phi_f0
    rate: float | None = None  # Q per unit alpha, m^3/s
    volume: float | None = None  # m^3 per unit of the model's volumes (b^3, A b, h b^2)
    geometry: str = "cylindrical"
    # the case's unit of injection rates: (its factor from m^3/s, its name),
    # e.g. (6e4, "L/min"); None: mL/min (:meth:`in_case_units`)
    rate_unit: tuple[float, str] | None = None

    @property
    def physical(self) -> bool:
        return self.length is not None

    def unit(self, quantity: str) -> tuple[float, str]:
        """The factor from the dimensionless value of ``quantity`` to the
        value stored in results, and that value's unit: SI where the scale
        is known, else "1" (a stress of a physical case without K too, in
        units of K: see :meth:`long_name`; "K" would read as kelvin)."""
        scale = {"length": self.length, "time": self.time, "stress": self.stress,
                 "rate": self.rate, "1": 1.0, "volume": self.volume,
                 "area": self.length and self.length**2,
                 "velocity": self.length and self.time and self.length / self.time}[quantity]
        if scale is not None:
            return scale, SI[quantity]
        return 1.0, "1"

    def long_name(self, quantity: str, name: str) -> str:
        """What a stored value of ``quantity`` named ``name`` is: the name,
        and in which unit of the model, where it is stored as "1"."""
        if self.unit(quantity)[1] != "1":
            return name
        words = IN_WORDS[quantity]
        if quantity == "volume" and self.geometry in VOLUME_UNIT:
            words = "{} / " + VOLUME_UNIT[self.geometry]
        return words.format(name)

    def porosity_of(self, phi):
        """The porosity phi_f = phi_f0 + (1 - phi_f0) phi of porosity changes
        ``phi`` (any shape): the one place of the definition (MODEL.md).
        Needs the relaxed porosity phi_f0 (``porosity``)."""
        return self.porosity + (1 - self.porosity) * phi

    def to_model(self, quantity: str, value):
        """``value`` of ``quantity`` as results and cases give it (SI where
        the scale is known) in the model's units: the one conversion."""
        return value / self.unit(quantity)[0]

    def from_model(self, quantity: str, value):
        """The inverse of :meth:`to_model`."""
        return value * self.unit(quantity)[0]

    def in_case_units(self, case_text: str, rates, controls) -> "Scales":
        """These scales with injection rates shown in the unit the case gives
        them in ('3.3 L/min' shown in L/min, not as 3300 mL/min): the unit of
        the first rate of ``case_text``'s schedule that is a nonzero number
        with a unit, its factor from that phase's rate in m^3/s (``rates``,
        one per phase, held as ``controls`` says; the schedule's phases come
        first). Unchanged where no phase gives a rate so (a dimensionless
        case, a case built in Python)."""
        import yaml

        try:
            data = yaml.load(case_text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
            given = [phase.get("rate") for phase in data["schedule"]["phases"]]
        except (yaml.YAMLError, TypeError, KeyError, AttributeError):
            return self
        for text, rate, control in zip(given, rates, controls):
            match = GIVEN_RATE.match(text) if isinstance(text, str) else None
            if match and control == "rate" and float(match[1]) != 0 and rate:
                return replace(self, rate_unit=(float(match[1]) / rate, match[2]))
        return self

    def shown(self, unit: str, quantity: str) -> tuple[float, str]:
        """The factor and unit in which people read a value stored in
        ``unit`` (:func:`display`), rates in the case's unit."""
        if unit == SI["rate"] and self.rate_unit is not None:
            return self.rate_unit
        return display(unit, quantity)

    def display(self, quantity: str) -> tuple[float, str]:
        """The factor from the dimensionless value of ``quantity`` to the
        value people read, and its unit (mm^2 or b^2, mL/min or alpha)."""
        factor, unit = self.unit(quantity)
        shown, label = self.shown(unit, quantity)
        if unit == "1" and quantity == "volume":
            label = VOLUME_UNIT.get(self.geometry, label)
        return factor * shown, label

    def format(self, quantity: str, value: float, digits: int = 4) -> str:
        """``value`` (dimensionless) as text in display units: '16 mL/min'."""
        factor, label = self.display(quantity)
        if label == "alpha":
            return f"alpha = {value:.{digits}g}"
        return f"{value * factor:.{digits}g} {label}" if label != "1" else f"{value:.{digits}g}"


def display(unit: str, quantity: str) -> tuple[float, str]:
    """The factor and unit in which people read a value stored in ``unit``
    (a result's units attribute): m^2 -> mm^2; a dimensionless value of
    ``quantity`` is labelled in the model's units (b^2, T_pe, alpha)."""
    if unit in DISPLAY and unit != "1":
        return DISPLAY[unit]
    if unit == "K":  # the units of stresses in K written before issue 26
        return 1.0, "K"
    return 1.0, DIMENSIONLESS[quantity]
