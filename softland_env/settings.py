"""What every env family's frozen settings class shares: fields with a unit, a check and a doc
line (:func:`setting`), their validation, ``replace``, ``as_dict`` and the kernels' settings
vector generated from the fields (:class:`Settings`).

A family's class is a frozen dataclass that subclasses :class:`Settings` and sets the class
attributes it reads: ``_scenario_keys`` and ``_validate_dispersion`` (its scenario variables),
``_kernel_fields`` and ``_derived`` (the layout of :meth:`Settings.kernel_vector`), and
``_checks`` / ``_check_words`` if it adds checks of its own. Every family carries the stage's
settings (mass, flows, the cycle, the sensor delay), so their cross-checks live here too.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import asdict, field, fields, replace
from typing import Any, ClassVar

import numpy as np

CHECKS: dict[str, Callable[[Any], bool]] = {
    "positive": lambda x: x > 0,
    "non_negative": lambda x: x >= 0,
    "finite": lambda x: True,
}
CHECK_WORDS = {
    "positive": "a positive finite number",
    "non_negative": "a non-negative finite number",
    "finite": "a finite number",
}


def setting(
    default: Any,
    unit: str,
    doc: str,
    check: str = "positive",
    kernel: bool = True,
    kind: str = "float",
) -> Any:
    """A dataclass field with its unit, its check and whether the kernels read it."""
    return field(
        default=default,
        metadata={"unit": unit, "doc": doc, "check": check, "kernel": kernel, "kind": kind},
    )


class Settings:
    """The behaviour shared by the families' frozen settings classes (see the module docstring)."""

    _scenario_keys: ClassVar[tuple[str, ...]]
    _validate_dispersion: ClassVar[Callable[..., dict[str, float]]]
    _kernel_fields: ClassVar[tuple[str, ...]]
    _derived: ClassVar[dict[str, Callable[[Any], float]]]
    _checks: ClassVar[dict[str, Callable[[Any], bool]]] = CHECKS
    _check_words: ClassVar[dict[str, str]] = CHECK_WORDS

    def __post_init__(self) -> None:
        cls = type(self)
        for f in fields(self):  # type: ignore[arg-type]  # subclasses are dataclasses
            kind = f.metadata["kind"]
            value = getattr(self, f.name)
            if kind == "dispersion":
                # Stored as a tuple of (variable, sigma) pairs in scenario-key order: hashable.
                if value is not None and not isinstance(value, (Mapping, tuple)):
                    raise ValueError(f"dispersion must be a mapping of sigmas, got {value!r}")
                given = dict(value) if value is not None else None
                sigma = cls._validate_dispersion(given, 1.0)
                object.__setattr__(self, f.name, tuple((k, sigma[k]) for k in cls._scenario_keys))
                continue
            if kind == "int":
                if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
                    raise ValueError(f"{f.name} must be an integer >= 1, got {value!r}")
                object.__setattr__(self, f.name, int(value))
                continue
            check = f.metadata["check"]
            if (
                isinstance(value, bool)
                or not isinstance(value, numbers.Real)
                or not math.isfinite(value)
                or not cls._checks[check](value)
            ):
                raise ValueError(f"{f.name} must be {cls._check_words[check]}, got {value!r}")
            object.__setattr__(self, f.name, float(value))
        self._check_stage()

    def _check_stage(self) -> None:
        """The cross-checks of the stage's settings, which every family carries."""
        s: Any = self
        if s.dry_mass >= s.initial_mass:
            raise ValueError(
                f"dry_mass ({s.dry_mass}) must be below initial_mass ({s.initial_mass})"
            )
        if s.min_flow > s.max_flow:
            raise ValueError(f"min_flow ({s.min_flow}) must not exceed max_flow ({s.max_flow})")
        cycles = s.sensor_delay / s.dt
        if abs(cycles - round(cycles)) > 1e-9 * max(1.0, cycles):
            raise ValueError(
                f"sensor_delay must be a multiple of dt ({s.dt} s), got {s.sensor_delay!r}"
            )

    # -- construction ----------------------------------------------------------------------------

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))  # type: ignore[arg-type]

    @classmethod
    def from_overrides(cls, overrides: Mapping[str, Any] | None = None) -> Any:
        """Design values with some replaced; an unknown name raises ``ValueError`` naming it."""
        return cls().replace(**dict(overrides or {}))

    def replace(self, **changes: Any) -> Any:
        """A validated copy with some settings changed; unknown names raise ``ValueError``."""
        known = self.field_names()
        unknown = sorted(set(changes) - set(known))
        if unknown:
            raise ValueError(f"unknown setting(s) {unknown}; known: {sorted(known)}")
        dispersion = changes.get("dispersion")
        if isinstance(dispersion, Mapping):  # a partial dict changes only the sigmas it names
            changes["dispersion"] = {**dict(self.dispersion), **dict(dispersion)}  # type: ignore[attr-defined]
        return replace(self, **changes)  # type: ignore[type-var]

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)  # type: ignore[call-overload]
        out["dispersion"] = dict(self.dispersion)  # type: ignore[attr-defined]
        return out

    # -- derived values --------------------------------------------------------------------------

    @property
    def drag_area(self) -> float:
        """cx * S / 2 [m^2] at the design values."""
        s: Any = self
        return 0.5 * s.drag_coefficient * s.reference_area

    @property
    def sensor_delay_cycles(self) -> int:
        """``sensor_delay`` in cycles."""
        s: Any = self
        return int(round(s.sensor_delay / s.dt))

    @property
    def sigma(self) -> dict[str, float]:
        """The effective sigma of each scenario variable: ``dispersion`` times the scale."""
        s: Any = self
        return type(self)._validate_dispersion(dict(s.dispersion), s.dispersion_scale)

    def kernel_vector(self) -> np.ndarray:
        """The float64 settings vector the compiled kernels read: the kernel fields in their
        order, then the derived values."""
        cls = type(self)
        values = [float(getattr(self, name)) for name in cls._kernel_fields]
        values += [float(derive(self)) for derive in cls._derived.values()]
        return np.array(values, dtype=np.float64)


def kernel_fields(cls: type) -> tuple[str, ...]:
    """The fields of a settings dataclass that the kernels read, in their slot order."""
    return tuple(f.name for f in fields(cls) if f.metadata["kernel"])


def kernel_layout(cls: Any, derived: dict[str, Callable[[Any], float]]) -> tuple[str, ...]:
    """Give a settings class its kernel vector (the kernel fields, then ``derived``'s values)
    and return the layout: one name per slot."""
    cls._kernel_fields = kernel_fields(cls)
    cls._derived = dict(derived)
    return cls._kernel_fields + tuple(derived)


def slot_in(layout: tuple[str, ...], name: str) -> int:
    """Index of a setting (or derived value) in a kernel vector of ``layout``."""
    try:
        return layout.index(name)
    except ValueError:
        raise KeyError(f"{name!r} is not read by the kernels; layout: {layout}") from None


__all__ = [
    "CHECKS",
    "CHECK_WORDS",
    "Settings",
    "kernel_fields",
    "kernel_layout",
    "setting",
    "slot_in",
]
