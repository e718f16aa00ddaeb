"""Quantities with units in scene files.

Scene values may be plain numbers (SI) or strings with units ("13 mm", "10 MPa",
"60 deg"). Parsing goes through `pint`, so anything pint understands works
("0.58 millimetre", "1.1 g/cm^3"). Internally everything is SI floats (angles in rad).
"""

from __future__ import annotations

import functools
import math

import pint


@functools.cache
def registry() -> pint.UnitRegistry:
    return pint.UnitRegistry()


class SceneError(ValueError):
    """Invalid scene input. The message names the offending field and the fix."""


def to_si(value: object, unit: str, field: str) -> float:
    """Convert `value` (number or string with units) to a float in `unit`.

    `unit` is the SI unit the model uses ("m", "Pa", "kg/m^3", "s", "rad", "" for
    dimensionless). A plain number is taken as already being in `unit`.
    Raises SceneError naming `field` on wrong dimensions, unparsable strings or NaN.
    """
    ureg = registry()
    if isinstance(value, bool):
        raise SceneError(f"{field}: expected a number{_unit_hint(unit)}, got a boolean {value!r}")
    if isinstance(value, (int, float)):
        x = float(value)
    elif isinstance(value, str):
        try:
            q = ureg.Quantity(value.strip())
        except Exception as exc:  # pint raises many different types
            raise SceneError(
                f"{field}: cannot read {value!r} as a quantity ({exc}); "
                f"write e.g. '{_example(unit)}'"
            ) from None
        target = ureg.Unit(unit) if unit else ureg.dimensionless
        if isinstance(q, (int, float)):
            x = float(q)
        else:
            if q.dimensionality != target.dimensionality:
                raise SceneError(
                    f"{field}: {value!r} has dimensions {q.dimensionality}, "
                    f"expected {target.dimensionality} (e.g. '{_example(unit)}')"
                )
            x = float(q.to(target).magnitude)
    else:
        raise SceneError(
            f"{field}: expected a number or a string with units{_unit_hint(unit)}, "
            f"got {type(value).__name__} {value!r}"
        )
    if not math.isfinite(x):
        raise SceneError(f"{field}: value {value!r} is not finite; give a finite number")
    return x


def _unit_hint(unit: str) -> str:
    return f" (in {unit} or with units)" if unit else ""


def _example(unit: str) -> str:
    return {
        "m": "13 mm",
        "Pa": "10 MPa",
        "kg/m^3": "1100 kg/m^3",
        "s": "0.1 s",
        "rad": "60 deg",
        "m/s": "2 mm/s",
        "m/s^2": "9.81 m/s^2",
        "": "0.5",
    }.get(unit, f"1 {unit}")
