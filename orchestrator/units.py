"""Units: the one conversion between what a component's FMU holds and what a mission or a connection means.

Every role variable has a unit (orchestrator.roles); an FMU says in its own unit what it holds, by a
`unit` attribute with an FMI <Unit>/<BaseUnit> definition, by a unit name seaair knows (UNITS), or - where
it declares none, as pythonfmu's FMUs cannot - by the scenario's `[components.X] units` table, keyed by
the FMU's variable names. Values go from the FMU's unit to the role's as SI = factor * value + offset on
both sides (FMI's BaseUnit), so `conversion` gives one (factor, offset) per variable; `Linear`, `RoleReader`
and `RoleWriter` apply them to whole vectors with arrays computed once, and do no arithmetic at all where
every factor is 1 and every offset 0 (the shipped FMUs, whose runs stay bit-identical).

A variable with no unit from the FMU or the scenario is taken to be in the role's unit, and the scenario
warns once (UnitAssumedWarning); only a unit that measures another quantity than the role's is refused.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # fmu.py imports this module: no import of it at run time
    from .fmu import FmuInfo


@dataclass(frozen=True)
class Unit:
    """SI base-unit exponents (kg, m, s, A, K, mol, cd, rad) with SI = factor * value + offset, as FMI's BaseUnit."""

    exponents: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0


def _u(kg: int = 0, m: int = 0, s: int = 0, K: int = 0, rad: int = 0, factor: float = 1.0,
       offset: float = 0.0) -> Unit:
    return Unit((kg, m, s, 0, K, 0, 0, rad), factor, offset)


_KNOT = 1852.0 / 3600.0
_DEG = math.pi / 180.0

# The units a scenario may name (and an FMU may use without defining them), by the names FMI tools write.
UNITS: dict[str, Unit] = {
    "1": _u(), "%": _u(factor=0.01),
    "m": _u(m=1), "km": _u(m=1, factor=1000.0), "nmi": _u(m=1, factor=1852.0),
    "m/s": _u(m=1, s=-1), "km/h": _u(m=1, s=-1, factor=1.0 / 3.6), "kn": _u(m=1, s=-1, factor=_KNOT),
    "m/s2": _u(m=1, s=-2),
    "rad": _u(rad=1), "deg": _u(rad=1, factor=_DEG),
    "rad/s": _u(s=-1, rad=1), "deg/s": _u(s=-1, rad=1, factor=_DEG), "1/s": _u(s=-1),
    "s": _u(s=1), "min": _u(s=1, factor=60.0), "h": _u(s=1, factor=3600.0),
    "kg": _u(kg=1),
    "W": _u(kg=1, m=2, s=-3), "kW": _u(kg=1, m=2, s=-3, factor=1000.0),
    "J": _u(kg=1, m=2, s=-2), "kJ": _u(kg=1, m=2, s=-2, factor=1000.0),
    "Wh": _u(kg=1, m=2, s=-2, factor=3600.0), "kWh": _u(kg=1, m=2, s=-2, factor=3.6e6),
    "K": _u(K=1), "degC": _u(K=1, offset=273.15),
    "K/m": _u(m=-1, K=1), "K/km": _u(m=-1, K=1, factor=1e-3),
    "degC/m": _u(m=-1, K=1), "degC/km": _u(m=-1, K=1, factor=1e-3),  # a gradient: a difference, no offset
}
UNIT_NAMES = tuple(UNITS)
IDENTITY = (1.0, 0.0)


class UnitError(ValueError):
    """A unit that cannot be converted to the one wanted: another quantity, or a name nobody defines."""


class UnitAssumedWarning(UserWarning):
    """A role variable whose FMU declares no unit and the scenario none: taken to be in the role's unit."""


def lookup(name: str) -> Unit:
    """A unit of the table by name; a UnitError lists the names there are."""
    unit = UNITS.get(name)
    if unit is None:
        raise UnitError(f"unknown unit {name!r}; known units: {', '.join(UNIT_NAMES)}")
    return unit


def fmu_unit(info: FmuInfo, name: str) -> Unit | None:
    """What an FMU's unit name means: its own <Unit> definition where it gives a <BaseUnit>, else the table's
    unit of that name, else None (unknown)."""
    defined = info.units.get(name)
    if defined is not None and _has_base_unit(info, name):
        return Unit(tuple(defined.exponents), float(defined.factor), float(defined.offset))
    return UNITS.get(name)


def _has_base_unit(info: FmuInfo, name: str) -> bool:
    # fmu.describe stores a <Unit> without <BaseUnit> as dimensionless; FMI says only "no base unit given"
    definitions = getattr(info.model_description, "unitDefinitions", None)
    if definitions is None:  # an FmuInfo made by hand: trust its units
        return True
    return any(u.name == name and u.baseUnit is not None for u in definitions)


def between(a: Unit, b: Unit) -> tuple[float, float]:
    """(factor, offset) taking a value in unit a to unit b (same quantity): SI = fa x + oa = fb y + ob."""
    if a.exponents != b.exponents:
        raise UnitError("they measure different quantities")
    if a == b:
        return IDENTITY
    return a.factor / b.factor, (a.offset - b.offset) / b.factor


@dataclass(frozen=True)
class VariableUnit:
    """The unit one FMU variable holds its value in, and who said so."""

    name: str | None   # None: neither the FMU nor the scenario gives one
    unit: Unit | None  # its meaning; None when the name is one nobody defines
    source: str        # "FMU", "scenario" or "none"


def variable_unit(info: FmuInfo, fmu_var: str, declared: Mapping[str, str] | None = None) -> VariableUnit:
    """The unit of `fmu_var` (the FMU's name): the FMU's, else the scenario's `units` declaration."""
    var = info.variables[fmu_var]
    said = (declared or {}).get(fmu_var)
    if var.unit:
        unit = fmu_unit(info, var.unit)
        if said is not None:
            wanted = lookup(said)
            if unit is None:  # the FMU names a unit it does not define: the scenario says what it is
                return VariableUnit(said, wanted, "scenario")
            if unit != wanted:
                raise UnitError(f"{fmu_var}: the FMU declares unit {var.unit!r}, the scenario's units say {said!r}")
        return VariableUnit(var.unit, unit, "FMU")
    if said is not None:
        return VariableUnit(said, lookup(said), "scenario")
    return VariableUnit(None, None, "none")


def to_role(vu: VariableUnit, role_unit: str | None) -> tuple[float, float]:
    """(factor, offset) from the variable's unit to the role's; identity where either has no unit."""
    if role_unit is None or vu.name is None:
        return IDENTITY
    if vu.unit is None:
        if vu.name == role_unit:  # spelled the same: what seaair has always taken as the same unit
            return IDENTITY
        raise UnitError(f"unit {vu.name} is not defined by the FMU and not one seaair knows ({', '.join(UNIT_NAMES)})")
    try:
        return between(vu.unit, lookup(role_unit))
    except UnitError:
        raise UnitError(f"unit {vu.name} does not measure {role_unit}") from None


def conversion(info: FmuInfo, fmu_var: str, role_unit: str | None,
               declared: Mapping[str, str] | None = None) -> tuple[float, float]:
    """(factor, offset) taking `fmu_var`'s value as the FMU holds it to `role_unit`: role = factor * fmu + offset."""
    if info.variables[fmu_var].kind != "real":
        return IDENTITY
    return to_role(variable_unit(info, fmu_var, declared), role_unit)


def unit_conversion(src: FmuInfo, src_unit: str | None, dst: FmuInfo, dst_unit: str | None) -> tuple[float, float]:
    """(factor, offset) taking a value in src's unit src_unit to dst's dst_unit (a connection); identity when
    either is unknown."""
    if not src_unit or not dst_unit or src_unit == dst_unit:
        return IDENTITY
    a, b = fmu_unit(src, src_unit), fmu_unit(dst, dst_unit)
    if a is None or b is None:
        return IDENTITY
    try:
        return between(a, b)
    except UnitError:
        raise ValueError(f"units {src_unit!r} and {dst_unit!r} measure different quantities") from None


def describe(from_name: str | None, to_name: str | None, fo: tuple[float, float] | None) -> str:
    """The conversion as `seaair check` shows it: "deg -> rad: x 0.0174533", "m -> m: none"."""
    if fo is None or to_name is None:
        return "-"
    if from_name is None:
        return f"none -> {to_name}: assumed"
    f, o = fo
    steps = ([f"x {f:.6g}"] if f != 1.0 else []) + ([f"{'+' if o >= 0 else '-'} {abs(o):.6g}"] if o != 0.0 else [])
    return f"{from_name} -> {to_name}: " + (" ".join(steps) if steps else "none")


# ---- vectors ------------------------------------------------------------------------------------------


class Linear:
    """role = factor * fmu + offset for a vector of values, arrays computed once; no arithmetic when identity."""

    __slots__ = ("factor", "offset", "inverse", "inverse_offset", "identity", "has_offset")

    def __init__(self, pairs: Sequence[tuple[float, float]]):
        self.factor = np.array([f for f, _ in pairs], dtype=float)
        self.offset = np.array([o for _, o in pairs], dtype=float)
        self.identity = bool(np.all(self.factor == 1.0) and np.all(self.offset == 0.0))
        self.has_offset = bool(np.any(self.offset != 0.0))
        self.inverse = 1.0 / self.factor
        self.inverse_offset = -self.offset / self.factor

    def apply(self, values: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """FMU units -> role units."""
        if self.identity:
            if out is None:
                return values
            out[...] = values
            return out
        out = np.multiply(values, self.factor, out=out)
        if self.has_offset:
            out += self.offset
        return out

    def invert(self, values: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Role units -> FMU units."""
        if self.identity:
            return values
        out = np.multiply(values, self.inverse, out=out)
        if self.has_offset:
            out += self.inverse_offset
        return out


class RoleReader:
    """A master Reader whose values come out in the roles' units. Names whose conversion is None (optional
    outputs the FMU lacks) read as NaN; a reader whose conversions are all identity hands out the master's
    own buffer, exactly as a plain Reader."""

    def __init__(self, master: Any, names: Sequence[str], conversions: Sequence[tuple[float, float] | None]):
        self.names = list(names)
        present = [i for i, c in enumerate(conversions) if c is not None]
        self.missing = [self.names[i] for i, c in enumerate(conversions) if c is None]
        self._reader = master.reader([self.names[i] for i in present]) if present else None
        self._complete = not self.missing
        self._idx = np.array(present, dtype=np.intp)
        self._linear = Linear([c for c in conversions if c is not None])
        self.values = np.full(len(self.names), np.nan)

    def read(self) -> np.ndarray:
        if self._reader is None:
            return self.values
        raw = self._reader.read()
        if self._complete:
            return raw if self._linear.identity else self._linear.apply(raw, out=self.values)
        self.values[self._idx] = self._linear.apply(raw)
        return self.values


class RoleWriter:
    """A master Writer taking values in the roles' units (every name must exist in its FMU)."""

    def __init__(self, master: Any, names: Sequence[str], conversions: Sequence[tuple[float, float]]):
        self.names = list(names)
        self._writer = master.writer(self.names)
        self._linear = Linear(list(conversions))
        self._buf = np.zeros(len(self.names))

    def write(self, values: Sequence[float] | np.ndarray) -> None:
        if self._linear.identity:
            self._writer.write(values)
        else:
            self._writer.write(self._linear.invert(np.asarray(values, dtype=float), out=self._buf))


__all__ = ["IDENTITY", "UNITS", "UNIT_NAMES", "Linear", "RoleReader", "RoleWriter", "Unit", "UnitAssumedWarning",
           "UnitError", "VariableUnit", "between", "conversion", "describe", "fmu_unit", "lookup", "to_role",
           "unit_conversion", "variable_unit"]
