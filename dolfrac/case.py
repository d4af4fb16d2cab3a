"""Case files: TOML -> validated, frozen pydantic models, with errors that name the field.

A case file describes one simulation: the mesh generator and its parameters, the rock,
the in-situ stress, boundary conditions, cracks (hydraulic "HF" and natural "NF"),
cavities, the fluid, the propagation control, PETSc options and the outputs. Quantities
are SI (Pa, m, s, Pa·s, m²/s per unit thickness); a few fields also accept an explicit
unit-suffixed key (``E_GPa``, ``sigma_H_MPa``, ...) that is converted to SI on load.
Stresses in ``[insitu]`` are compressive magnitudes (positive = compression), as in the
paper; the solver works with tension positive.

Public API::

    case = load_case("demos/griffith.toml")      # or parse_case(dict)
    case.material.E, case.domain_bounds(), case.wellbore()

Any problem raises :class:`CaseError` (a ``ValueError``) whose message has one
``dotted.path: message`` line per problem, e.g. ``material.E: must be > 0 (got -3e9)``.
Only the standard library, numpy, pydantic and :func:`dolfrac.meshing.estimate_cells`
(pure Python) are imported here (no gmsh, no DOLFINx).

Besides the case file itself this module checks what a run is given with it: a saved
step to restart from (:func:`read_state`, :func:`validate_state`) and PETSc options from
the command line (:func:`parse_petsc_args`, :func:`with_petsc_options`).
"""

import difflib
import json
import math
import os
import re
import stat
import tomllib
from collections.abc import Mapping
from decimal import Decimal
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, get_args

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    StrictBool,
    StrictInt,
    StrictStr,
    ValidationError,
    model_validator,
)

from dolfrac.meshing import DEFAULT_MAX_CELLS, estimate_cells

__all__ = [
    "BOUNDARIES",
    "GENERATORS",
    "GENERATOR_PARAMS",
    "BC",
    "Case",
    "CaseError",
    "CaseInfo",
    "Cavity",
    "Crack",
    "Fluid",
    "Injection",
    "Proppant",
    "Stage",
    "InSitu",
    "Load",
    "Material",
    "Mesh",
    "Numerics",
    "Output",
    "Probe",
    "Propagation",
    "Solver",
    "Traction",
    "crossing_cracks",
    "load_case",
    "parse_case",
    "parse_petsc_args",
    "read_state",
    "validate_state",
    "with_petsc_options",
]

# Limits on what a case file (or a restart state) may ask for.
MAX_CASE_BYTES = 1 << 20  # a case file is a short text: at most 1 MiB
MAX_STATE_BYTES = 64 << 20  # a restart state holds the grown cracks: at most 64 MiB
MAX_NESTING = 32  # tables/arrays nested deeper than this are refused (a real case has 6)
MAX_CRACK_POINTS = 10_000  # points per crack polyline, and of all cracks together
MAX_ISSUES_SHOWN = 50  # lines of a CaseError message (all are kept in ``issues``)

# What a restart state (driver.save_geometry) must hold; extra keys are allowed.
STATE_KEYS = ("step", "kind", "cracks", "penetrated", "strategy", "kinks", "kink_corrections")
STATE_CRACK_KEYS = ("points", "tip_start", "tip_end", "kind", "state")
TIP_STATES = ("active", "none", "penetrated", "left-domain", "arrested", "natural", "propped", "waiting",
              "junction")

GeneratorName = Literal["plate", "plate_with_hole", "plate_with_holes", "panel", "base_case", "two_stage",
                        "frictional_plate"]
SideName = Literal["left", "right", "bottom", "top"]
GENERATORS: tuple[str, ...] = get_args(GeneratorName)
SIDES: tuple[str, ...] = get_args(SideName)
# Boundaries of every mesh with a wellbore; plate_with_holes names its holes' walls
# (``Mesh.holes``: "hole0", "hole1", ... or the names given in mesh.params.holes).
BOUNDARIES: tuple[str, ...] = (*SIDES, "wellbore")
HOLE_KEYS = ("center", "radius", "h", "width", "name")  # as meshes.generators.HOLE_KEYS
MAX_PROBE_SAMPLES = 10_000  # sample points of all [[probe]] lines together

# Keyword parameters of the generators in meshes/generators.py (kept in sync by a test).
# "required" have no default in the generator; everything else is optional.
GENERATOR_PARAMS: dict[str, dict[str, tuple[str, ...]]] = {
    "plate": {"required": ("width", "height", "h"), "optional": ("center", "refine")},
    "plate_with_hole": {"required": ("width", "height", "h"),
                        "optional": ("hole_center", "hole_radius", "h_hole", "refine")},
    "plate_with_holes": {"required": ("width", "height", "h", "holes"), "optional": ("center", "refine")},
    "panel": {"required": (), "optional": ("h", "h_crack", "crack_band")},
    "base_case": {"required": (), "optional": ("h", "h_hole", "h_path", "path_band",
                                               "h_cavity", "cavity_band")},
    "two_stage": {"required": (), "optional": ("h", "h_zone", "zone", "zone_band")},
    "frictional_plate": {"required": (), "optional": ("h", "refine")},
}
# Generator parameters that are lengths (m) and must be > 0; points [x, y]; boxes.
_POSITIVE_PARAMS = {"width", "height", "h", "hole_radius", "h_hole", "h_crack", "crack_band",
                    "h_path", "path_band", "h_cavity", "cavity_band", "h_zone", "zone_band"}
_POINT_PARAMS = {"center", "hole_center"}
_BOX_PARAMS = {"zone"}

# Fixed domains of the paper's generators: (xmin, ymin, xmax, ymax) and meshed holes.
_FIXED_BOUNDS = {
    "panel": (0.0, 0.0, 3.0, 3.0),
    "base_case": (-5.0, -2.5, 5.0, 2.5),
    "two_stage": (-50.0, -50.0, 50.0, 50.0),
    "frictional_plate": (-10.0, -10.0, 10.0, 10.0),
}
_BASE_CASE_WELLBORE = ((0.0, 0.0), 0.1)
_HOLE_DEFAULTS = {"hole_center": (0.0, 0.0), "hole_radius": 0.1}

# Unit-suffixed alternative keys, for the "required" hints: SI field -> (alias key, SI unit).
_ALIAS_OF: dict[str, tuple[str, str]] = {}


# ----------------------------------------------------------------------------- errors
class CaseError(ValueError):
    """An invalid case file or dict (or restart state: ``what``).

    ``issues`` is a list of ``(dotted_path, message)``; ``str(err)`` has one
    ``path: message`` line per issue (the first ``MAX_ISSUES_SHOWN``), after a header
    naming the ``source``; a single issue without a path is one line.
    """

    def __init__(self, issues, source="<dict>", what="case"):
        if isinstance(issues, str):
            issues = [("", issues)]
        self.issues = list(issues)
        self.source = str(source)
        header = f"invalid {what} {self.source}"
        if len(self.issues) == 1 and not self.issues[0][0]:
            super().__init__(f"{header}: {self.issues[0][1]}")
            return
        lines = [f"{p}: {m}" if p else m for p, m in self.issues[:MAX_ISSUES_SHOWN]]
        if len(self.issues) > MAX_ISSUES_SHOWN:
            lines.append(f"... and {len(self.issues) - MAX_ISSUES_SHOWN} more problems")
        super().__init__(f"{header}:\n" + "\n".join("  " + s for s in lines))


class _Issues(ValueError):
    """Raised inside validators: ``items`` are (relative loc tuple, message)."""

    def __init__(self, items):
        self.items = list(items)
        super().__init__("; ".join(m for _, m in self.items))


def _finite(x) -> bool:
    """``x`` (a number) is finite; an integer too large for a float is not."""
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


def _fmt(x) -> str:
    """Short, exact-looking number: -3e9, 0.5, 12, 1.5e-05."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return repr(x)
    if isinstance(x, int):
        if not _finite(x):
            return f"an integer of about {int(x.bit_length() * math.log10(2))} digits"
        return str(x) if abs(x) < 10**6 else _fmt(float(x))
    if not math.isfinite(x):
        return repr(x)
    if x == 0:
        return "0"
    if 1e-4 <= abs(x) < 1e6:
        s = repr(x)
        return s[:-2] if s.endswith(".0") else s
    for digits in range(17):
        s = f"{x:.{digits}e}"
        if float(s) == x:
            break
    mantissa, exponent = s.split("e")
    if "." in mantissa:
        mantissa = mantissa.rstrip("0").rstrip(".")
    return f"{mantissa}e{int(exponent)}"


def _short(s: str, n: int = 60) -> str:
    """repr of a string, cut to about ``n`` characters."""
    return repr(s) if len(s) <= n else f"{s[:n]!r}... ({len(s)} characters)"


def _show(v) -> str:
    """A value as the user wrote it, for 'got ...' parts of messages (long ones cut)."""
    if isinstance(v, (list, tuple)):
        shown = ", ".join(_show(c) for c in v[:8])
        return "[" + shown + (f", ... ({len(v)} items)" if len(v) > 8 else "") + "]"
    if isinstance(v, Mapping):
        return "a table"
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return _fmt(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return _short(v)
    return repr(v)


def _pt(p) -> str:
    return f"({float(p[0])!r}, {float(p[1])!r})"


def _dom(b) -> str:
    return f"[{_fmt(b[0])}, {_fmt(b[2])}] x [{_fmt(b[1])}, {_fmt(b[3])}]"


def _path(loc) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def _unknown_key(key, allowed) -> str:
    msg = f"unknown key {_short(str(key))}"
    close = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
    if close:
        return msg + f" (did you mean {close[0]!r}?)"
    return msg + f" (allowed: {', '.join(allowed)})"


_SIMPLE_MESSAGES = {
    "float_type": "must be a number",
    "float_parsing": "must be a number",
    "int_type": "must be an integer",
    "int_from_float": "must be an integer",
    "bool_type": "must be true or false",
    "string_type": "must be a string",
    "finite_number": "must be a finite number",
    "dict_type": "must be a table",
    "model_type": "must be a table",
    "model_attributes_type": "must be a table",
    "tuple_type": "must be an array",
    "list_type": "must be an array",
}
_COMPARISONS = {"greater_than": ("gt", ">"), "greater_than_equal": ("ge", ">="),
                "less_than": ("lt", "<"), "less_than_equal": ("le", "<=")}


def _convert(exc: ValidationError) -> list[tuple[str, str]]:
    """pydantic errors -> [(dotted path, readable message)], duplicates removed."""
    out: list[tuple[str, str]] = []
    errors = exc.errors(include_url=False)
    for e in errors:
        loc, kind, ctx, value = tuple(e["loc"]), e["type"], e.get("ctx") or {}, e.get("input")
        if kind == "too_short" and any(len(o["loc"]) > len(loc) and tuple(o["loc"][:len(loc)]) == loc
                                       for o in errors):
            continue  # an array counted short only because some of its items were invalid
        error = ctx.get("error")
        if isinstance(error, _Issues):
            out.extend((_path(loc + tuple(sub)), msg) for sub, msg in error.items)
            continue
        if kind == "value_error":
            msg = str(error) if error is not None else e["msg"].removeprefix("Value error, ")
        elif kind == "extra_forbidden":
            loc, msg = loc[:-1], f"unknown key {loc[-1]!r}"
        elif kind == "missing":
            alias = _ALIAS_OF.get(str(loc[-1]))
            msg = "required" + (f" (give `{loc[-1]}` in {alias[1]} or `{alias[0]}`)" if alias else "")
        elif kind == "literal_error":
            expected = ctx.get("expected", "").replace(" or ", ", ")
            msg = f"must be one of {expected} (got {_show(value)})"
        elif kind in _COMPARISONS:
            key, op = _COMPARISONS[kind]
            msg = f"must be {op} {_fmt(ctx.get(key))} (got {_show(value)})"
        elif kind == "too_short" and loc and loc[-1] == "points":
            msg = (f"a crack needs at least {ctx.get('min_length')} points "
                   f"(got {ctx.get('actual_length')})")
        elif kind == "too_short":
            msg = f"must have at least {ctx.get('min_length')} items (got {ctx.get('actual_length')})"
        elif kind == "too_long" and loc and loc[-1] == "points":
            msg = (f"a crack may have at most {ctx.get('max_length')} points "
                   f"(got {ctx.get('actual_length')})")
        elif kind == "too_long":
            msg = f"must have at most {ctx.get('max_length')} items (got {ctx.get('actual_length')})"
        elif kind in ("tuple_type", "list_type") and isinstance(value, Mapping) and len(loc) == 1:
            msg = f"must be an array of tables: write [[{loc[0]}]], not [{loc[0]}]"
        elif kind in _SIMPLE_MESSAGES:
            msg = f"{_SIMPLE_MESSAGES[kind]} (got {_show(value)})"
        else:
            msg = e["msg"][:1].lower() + e["msg"][1:]
        out.append((_path(loc), msg))
    seen, unique = set(), []
    for item in out:
        if item not in seen:
            seen.add(item)
            unique.append(item)
    return unique


# ------------------------------------------------------------------------ value types
def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_real(v) -> bool:
    """A finite number (an integer too large for a float is not)."""
    return _is_number(v) and _finite(v)


def _pair_validator(what: str):
    def check(v):
        if isinstance(v, (list, tuple)) and len(v) == 2 and all(_is_number(c) for c in v):
            if not all(_finite(c) for c in v):
                raise ValueError(f"must be finite (got {_show(v)})")
            return (float(v[0]), float(v[1]))
        raise ValueError(f"must be {what} (got {_show(v)})")
    return BeforeValidator(check)


Num = Annotated[float, Strict()]
Positive = Annotated[Num, Field(gt=0)]
NonNegative = Annotated[Num, Field(ge=0)]
Point = Annotated[tuple[float, float], _pair_validator("a point [x, y] of two numbers")]
Vector = Annotated[tuple[float, float], _pair_validator("a vector [x, y] of two numbers (Pa)")]


def _scale(raw, factor: str):
    """raw (number, or array of numbers) * factor, exactly in decimal; None if not numeric."""
    if _is_number(raw):
        d = Decimal(raw) if isinstance(raw, int) else Decimal(repr(float(raw)))
        return float(d * Decimal(factor))
    if isinstance(raw, (list, tuple)) and all(_is_number(c) for c in raw):
        return [_scale(c, factor) for c in raw]
    return None


class _Section(BaseModel):
    """Base of every case-file table: frozen, unknown keys are errors, finite floats.

    ``UNIT_KEYS`` maps an alternative key to (SI field, factor, its unit, SI unit).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    UNIT_KEYS: ClassVar[dict[str, tuple[str, str, str, str]]] = {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        for alias, (field, _factor, _unit, si) in cls.UNIT_KEYS.items():
            _ALIAS_OF[field] = (alias, si)

    @model_validator(mode="before")
    @classmethod
    def _keys_and_units(cls, data):
        if not isinstance(data, Mapping):
            return data
        allowed = list(cls.model_fields) + list(cls.UNIT_KEYS)
        issues = [((), _unknown_key(key, allowed)) for key in data if key not in allowed]
        data = dict(data)
        for alias, (field, factor, unit, si) in cls.UNIT_KEYS.items():
            if alias in data and field in data:
                issues.append(((alias,), f"give either `{field}` (in {si}) or `{alias}` "
                                         f"(in {unit}), not both"))
            elif isinstance(data.get(field), str):
                issues.append(((field,), f"got the string {data[field]!r}; use a number in "
                                         f"{si} or the `{alias}` key"))
            elif alias in data:
                raw = data.pop(alias)
                value = _scale(raw, factor)
                if value is None:
                    issues.append(((alias,), f"must be a number in {unit} (got {_show(raw)})"))
                else:
                    data[field] = value
        if issues:
            raise _Issues(issues)
        return cls._defaults(data)

    @classmethod
    def _defaults(cls, data: dict) -> dict:
        """Hook: fill defaults that depend on other keys (raw dict, SI units)."""
        return data


# --------------------------------------------------------------------------- sections
_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


def _check_name(name: str) -> str:
    if not _NAME_RE.fullmatch(name) or len(name) > 100:
        raise ValueError(f"must be a simple name of letters, digits, '.', '_' or '-' "
                         f"(it names the output folder results/<name>; got {_short(name)})")
    return name


def _check_boundary_name(name: str) -> str:
    """A side, "wellbore", or a hole's name (checked against the mesh by ``Case``)."""
    if not _NAME_RE.fullmatch(name) or len(name) > 100:
        raise ValueError(f"must be one of {', '.join(map(repr, BOUNDARIES))} or the name of a hole of "
                         f"plate_with_holes (got {_short(name)})")
    return name


def _hole_issues(holes, loc) -> list:
    """Problems of ``mesh.params.holes`` (plate_with_holes): a non-empty array of tables
    with ``center`` and ``radius`` (and optional ``h``, ``width`` > 0 and a ``name``
    that is not a side's or another hole's)."""
    if not (isinstance(holes, list) and holes):
        return [(loc, "must be a non-empty array of hole tables (write [[mesh.params.holes]] with "
                      "center and radius)")]
    issues, names = [], {}
    for i, hole in enumerate(holes):
        where = loc + (i,)
        if not isinstance(hole, Mapping):
            issues.append((where, f"must be a table with center and radius (got {_show(hole)})"))
            continue
        issues += [(where, _unknown_key(k, list(HOLE_KEYS))) for k in hole if k not in HOLE_KEYS]
        c = hole.get("center")
        if c is None:
            issues.append((where + ("center",), "required (the hole's centre [x, y], m)"))
        elif not (isinstance(c, list) and len(c) == 2 and all(map(_is_real, c))):
            issues.append((where + ("center",), f"must be a point [x, y] (got {_show(c)})"))
        for key in ("radius", "h", "width"):
            v = hole.get(key)
            if v is None:
                if key == "radius":
                    issues.append((where + (key,), "required (m)"))
            elif not (_is_real(v) and v > 0):
                issues.append((where + (key,), f"must be a finite number > 0 (m) (got {_show(v)})"))
        name = hole.get("name", f"hole{i}")
        if not isinstance(name, str) or not _NAME_RE.fullmatch(name) or len(name) > 100:
            issues.append((where + ("name",), f"must be a simple name of letters, digits, '.', '_' or '-' "
                                              f"(got {_show(name)})"))
        elif name in BOUNDARIES or name in names:
            other = "a side of the plate" if name in BOUNDARIES else f"holes[{names[name]}]"
            issues.append((where + ("name",), f"{name!r} already names {other}"))
        else:
            names[name] = i
    return issues


class CaseInfo(_Section):
    """``[case]``: name (also the default output folder), kind, description."""

    name: Annotated[StrictStr, AfterValidator(_check_name)]
    kind: Literal["static", "propagation", "hydraulic"]
    description: StrictStr | None = None


def _check_refine(spec, loc) -> list:
    issues = []
    if not isinstance(spec, Mapping):
        return [(loc, f"must be a table with one of 'segment', 'disk', 'ring', 'box' (got {_show(spec)})")]
    allowed = ["segment", "disk", "ring", "box", "h", "width"]
    issues += [(loc, _unknown_key(k, allowed)) for k in spec if k not in allowed]
    shapes = [k for k in ("segment", "disk", "ring", "box") if k in spec]
    if len(shapes) != 1:
        issues.append((loc, "needs exactly one of 'segment', 'disk', 'ring' or 'box'"))
    h = spec.get("h")
    if not (_is_real(h) and h > 0):
        issues.append((loc + ("h",), f"must be a finite number > 0 (m) (got {_show(h)})"
                       if "h" in spec else "required (the fine element size, m)"))
    if "width" in spec and not (_is_real(spec["width"]) and spec["width"] > 0):
        issues.append((loc + ("width",), f"must be a finite number > 0 (m) (got {_show(spec['width'])})"))
    elif "width" not in spec and shapes and shapes[0] in ("segment", "disk", "ring"):
        issues.append((loc + ("width",), "required for a 'segment', 'disk' or 'ring' refinement "
                                         "(transition distance, m)"))
    if len(shapes) == 1:
        shape, value = shapes[0], spec[shapes[0]]
        if shape == "segment":
            ok = (isinstance(value, list) and len(value) == 2
                  and all(isinstance(p, list) and len(p) == 2 and all(map(_is_real, p))
                          for p in value))
            what = "[[x0, y0], [x1, y1]]"
        elif shape in ("disk", "ring"):
            ok = (isinstance(value, list) and len(value) == 2 and isinstance(value[0], list)
                  and len(value[0]) == 2 and all(map(_is_real, value[0]))
                  and _is_real(value[1]) and value[1] > 0)
            what = "[[cx, cy], radius > 0]"
        else:
            ok = (isinstance(value, list) and len(value) == 4 and all(map(_is_real, value))
                  and value[0] < value[2] and value[1] < value[3])
            what = "[xmin, ymin, xmax, ymax] with xmin < xmax, ymin < ymax"
        if not ok:
            issues.append((loc + (shape,), f"must be {what} (got {_show(value)})"))
    return issues


def _is_toml_value(v) -> bool:
    if isinstance(v, (bool, int, float, str)):
        return True
    if isinstance(v, list):
        return all(_is_toml_value(c) for c in v)
    if isinstance(v, Mapping):
        return all(isinstance(k, str) and _is_toml_value(c) for k, c in v.items())
    return False


class Mesh(_Section):
    """``[mesh]``: a generator of meshes/generators.py and its keyword ``params`` (m).

    ``max_cells``: the largest mesh the case may ask for (estimated before meshing by
    :func:`dolfrac.meshing.estimate_cells`)."""

    generator: GeneratorName
    params: dict[str, Any] = Field(default_factory=dict)
    max_cells: Annotated[StrictInt, Field(gt=0)] = DEFAULT_MAX_CELLS

    @model_validator(mode="after")
    def _check_params(self):
        spec, p, issues = GENERATOR_PARAMS[self.generator], self.params, []
        allowed = spec["required"] + spec["optional"]
        for key, value in p.items():
            loc = ("params", key)
            if key not in allowed:
                msg = _unknown_key(key, list(allowed)).replace(
                    f"unknown key {_short(key)}", f"unknown parameter {_short(key)} for generator "
                                            f"{self.generator!r}", 1)
                issues.append((loc, msg))
            elif not _is_toml_value(value):
                issues.append((loc, f"must be a number, string, array or table (got {value!r})"))
            elif key in _POSITIVE_PARAMS:
                if not _is_number(value):
                    issues.append((loc, f"must be a number (got {_show(value)})"))
                elif not (_finite(value) and value > 0):
                    issues.append((loc, f"must be > 0 (got {_show(value)})"))
            elif key in _POINT_PARAMS:
                if not (isinstance(value, list) and len(value) == 2
                        and all(map(_is_real, value))):
                    issues.append((loc, f"must be a point [x, y] (got {_show(value)})"))
            elif key in _BOX_PARAMS:
                if not (isinstance(value, list) and len(value) == 4 and all(map(_is_real, value))
                        and value[0] < value[2] and value[1] < value[3]):
                    issues.append((loc, f"must be [xmin, ymin, xmax, ymax] with xmin < xmax and "
                                        f"ymin < ymax (got {_show(value)})"))
            elif key == "holes":
                issues += _hole_issues(value, loc)
            elif key == "refine":
                if not isinstance(value, list):
                    issues.append((loc, "must be an array of refinement tables "
                                        "(write [[mesh.params.refine]])"))
                else:
                    for i, s in enumerate(value):
                        issues += _check_refine(s, loc + (i,))
        for key in spec["required"]:
            if key not in p:
                issues.append((("params", key), f"required by generator {self.generator!r} (m)"))
        if not issues:
            x0, y0, x1, y1 = self.bounds()
            where = (("params", "hole_center"),) if self.generator != "plate_with_holes" else \
                tuple(("params", "holes", i) for i in range(len(self.holes())))
            for loc, (name, (cx, cy), r) in zip(where, self.holes()):
                if not (x0 < cx - r and cx + r < x1 and y0 < cy - r and cy + r < y1):
                    issues.append((loc, f"the hole (centre {_pt((cx, cy))}, radius {_fmt(r)}) is not "
                                        f"strictly inside the domain {_dom(self.bounds())}"))
            for i, (_, ci, ri) in enumerate(self.holes()):
                for j, (_, cj, rj) in enumerate(self.holes()[:i]):
                    if math.dist(ci, cj) <= ri + rj:
                        issues.append((where[i], f"overlaps or touches holes[{j}] (centre distance "
                                                 f"{_fmt(math.dist(ci, cj))} m, radii {_fmt(ri)} + {_fmt(rj)} m)"))
        if not issues:
            issues += self._size_issues()
        if issues:
            raise _Issues(issues)
        return self

    def _size_issues(self) -> list:
        cells = estimate_cells(self.generator, self.params)
        if cells <= self.max_cells:
            return []
        return [((), f"the mesh would have about {_fmt(float(f'{cells:.2g}'))} cells (estimated from the "
                     f"sizes in mesh.params), more than max_cells = {self.max_cells}; use larger "
                     f"sizes, or raise the limit with `max_cells = N` in [mesh]")]

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the rectangle the generator meshes (m)."""
        if self.generator in _FIXED_BOUNDS:
            return _FIXED_BOUNDS[self.generator]
        w, h = float(self.params["width"]), float(self.params["height"])
        # plate_with_hole is always centred at (0, 0); plate and plate_with_holes at `center`.
        cx, cy = (self.params.get("center", (0.0, 0.0)) if self.generator in ("plate", "plate_with_holes")
                  else (0.0, 0.0))
        cx, cy = float(cx), float(cy)
        return (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)

    def holes(self) -> list[tuple[str, tuple[float, float], float]]:
        """(boundary name, (cx, cy), radius) of every meshed hole: the wellbore, or the
        holes of ``plate_with_holes`` ("hole<i>" unless named)."""
        if self.generator == "plate_with_holes":
            return [(str(hh.get("name", f"hole{i}")), (float(hh["center"][0]), float(hh["center"][1])),
                     float(hh["radius"])) for i, hh in enumerate(self.params["holes"])]
        hole = self.hole()
        return [] if hole is None else [("wellbore", *hole)]

    def hole(self) -> tuple[tuple[float, float], float] | None:
        """((cx, cy), radius) of the meshed wellbore hole, or None."""
        if self.generator == "base_case":
            return _BASE_CASE_WELLBORE
        if self.generator == "plate_with_hole":
            c = self.params.get("hole_center", _HOLE_DEFAULTS["hole_center"])
            r = self.params.get("hole_radius", _HOLE_DEFAULTS["hole_radius"])
            return ((float(c[0]), float(c[1])), float(r))
        return None


class Material(_Section):
    """``[material]``: linear elastic rock, its fracture toughness and its tensile
    strength T0 (Pa, the HF–NF crossing criterion: an HF crosses an NF where the stress
    normal to its plane reaches T0 before the NF slips)."""

    UNIT_KEYS = {"E_GPa": ("E", "1e9", "GPa", "Pa"),
                 "K_IC_MPa_sqrtm": ("K_IC", "1e6", "MPa·m^½", "Pa·m^½"),
                 "T0_MPa": ("T0", "1e6", "MPa", "Pa")}
    E: Positive
    nu: Annotated[Num, Field(ge=0, lt=0.5)]
    K_IC: NonNegative = 1e6
    T0: NonNegative = 0.0
    plane: Literal["strain", "stress"] = "strain"

    @property
    def E_prime(self) -> float:
        """Plane-strain modulus E/(1 - ν²) for plane strain, E for plane stress (Pa)."""
        return self.E / (1.0 - self.nu**2) if self.plane == "strain" else self.E


class InSitu(_Section):
    """``[insitu]``: far-field stresses as compressive magnitudes (Pa, >= 0)."""

    UNIT_KEYS = {"sigma_H_MPa": ("sigma_H", "1e6", "MPa", "Pa"),
                 "sigma_h_MPa": ("sigma_h", "1e6", "MPa", "Pa")}
    sigma_H: NonNegative = 0.0
    sigma_h: NonNegative = 0.0
    sigma_H_direction: Literal["x", "y"] = "x"


class Traction(_Section):
    """``[[traction]]``: a constant traction vector [tx, ty] (Pa) on a named boundary,
    or a pressure p (Pa): the traction −p n, n the outward normal of the rock (on a
    hole's wall p pushes the wall away from the hole: an internal pressure)."""

    UNIT_KEYS = {"value_MPa": ("value", "1e6", "MPa", "Pa"), "pressure_MPa": ("pressure", "1e6", "MPa", "Pa")}
    boundary: Annotated[StrictStr, AfterValidator(_check_boundary_name)]
    value: Vector | None = None
    pressure: Num | None = None

    @model_validator(mode="after")
    def _check(self):
        if (self.value is None) == (self.pressure is None):
            raise _Issues([((), "give either `value` = [tx, ty] (a traction, Pa) or `pressure` "
                                "(Pa, the traction -p n)")])
        return self


class Load(_Section):
    """``[[load]]``: a point force [fx, fy] (N per m of thickness) at ``point`` [x, y] (m)."""

    UNIT_KEYS = {"force_kN": ("force", "1e3", "kN/m", "N/m")}
    point: Point
    force: Annotated[tuple[float, float], _pair_validator("a force [fx, fy] of two numbers (N/m)")]


class Probe(_Section):
    """``[[probe]]``: where σ and u are written at every step (``steps/probes_XXXX.csv``):
    a ``point`` [x, y], or a ``line`` [[x0, y0], [x1, y1]] sampled at ``n`` equally
    spaced points (ends included), with the opening and slip of every crack it crosses."""

    name: Annotated[StrictStr, AfterValidator(_check_name)] | None = None
    point: Point | None = None
    line: tuple[Point, Point] | None = None
    n: Annotated[StrictInt, Field(ge=2, le=MAX_PROBE_SAMPLES)] = 50

    @model_validator(mode="after")
    def _check(self):
        issues = []
        if (self.point is None) == (self.line is None):
            issues.append(((), "give either `point` = [x, y] or `line` = [[x0, y0], [x1, y1]]"))
        elif self.point is not None and "n" in self.model_fields_set:
            issues.append((("n",), "only for a `line` (the number of sample points)"))
        elif self.line is not None and math.dist(*self.line) == 0:
            issues.append((("line",), f"the two ends are the same point {_pt(self.line[0])}"))
        if issues:
            raise _Issues(issues)
        return self


class BC(_Section):
    """``[[bc]]``: displacement constraint on a boundary (a side or a hole's wall: a
    ``"fixed"`` wall is a rigid pin bonded to the hole), or at one point."""

    boundary: Annotated[StrictStr, AfterValidator(_check_boundary_name)] | None = None
    type: Literal["fixed", "roller_x", "roller_y", "point_fixed", "point_roller_x", "point_roller_y"]
    point: Point | None = None

    @model_validator(mode="after")
    def _check(self):
        issues = []
        if self.type.startswith("point_"):
            if self.point is None:
                issues.append((("point",), f"required for type = {self.type!r} ([x, y], m)"))
            if self.boundary is not None:
                issues.append((("boundary",), f"not used with type = {self.type!r} (give `point`)"))
        else:
            if self.boundary is None:
                issues.append((("boundary",), f"required for type = {self.type!r}"))
            if self.point is not None:
                issues.append((("point",), "only for the point_* types"))
        if issues:
            raise _Issues(issues)
        return self


_NF_ONLY = ("phi_f_deg", "cf", "kN", "kT")


class Crack(_Section):
    """``[[crack]]``: a polyline crack, hydraulic (HF, pressurised) or natural (NF, frictional)."""

    UNIT_KEYS = {"pressure_MPa": ("pressure", "1e6", "MPa", "Pa"),
                 "cf_MPa": ("cf", "1e6", "MPa", "Pa"),
                 "kN_GPa_per_m": ("kN", "1e9", "GPa/m", "Pa/m"),
                 "kT_GPa_per_m": ("kT", "1e9", "GPa/m", "Pa/m")}
    points: Annotated[tuple[Point, ...], Field(min_length=2, max_length=MAX_CRACK_POINTS)]
    kind: Literal["HF", "NF"] = "HF"
    pressure: Num = 0.0
    phi_f_deg: Annotated[Num, Field(ge=0, lt=90)] | None = None
    cf: NonNegative | None = None
    kN: Positive | None = None
    kT: Positive | None = None

    @classmethod
    def _defaults(cls, data):
        if data.get("kind") == "NF" and "cf" not in data:
            data["cf"] = 0.0
        return data

    @model_validator(mode="after")
    def _check(self):
        issues = []
        pts = self.points
        scale = max(1.0, max(abs(c) for p in pts for c in p))
        for i in range(len(pts) - 1):
            if math.dist(pts[i], pts[i + 1]) <= 1e-12 * scale:
                issues.append((("points", i + 1), f"zero-length segment: point {_pt(pts[i + 1])} "
                                                  f"repeats the previous point"))
        if self.kind == "NF":
            units = {"phi_f_deg": "degrees", "kN": "Pa/m, or kN_GPa_per_m",
                     "kT": "Pa/m, or kT_GPa_per_m"}
            for key, unit in units.items():
                if getattr(self, key) is None:
                    issues.append(((key,), f"required for kind = 'NF' ({unit})"))
            if "pressure" in self.model_fields_set:
                issues.append((("pressure",), "only for kind = 'HF' (natural-fracture faces "
                                              "carry contact tractions)"))
        else:
            for key in _NF_ONLY:
                if getattr(self, key) is not None:
                    issues.append(((key,), "only for kind = 'NF'"))
        if issues:
            raise _Issues(issues)
        return self


class Numerics(_Section):
    """``[numerics]``: the discretisation parameters, each with the default the
    verification was measured with. ``quadrature_degree``: of the sub-cell integrals of
    enriched cells; ``sif_radius`` (m): the largest interaction-integral domain radius
    before the caps by the neighbouring features (0.9× the clearance to a cavity,
    another crack, the boundary or a hole, and the straight part behind the tip);
    default: the crack scale a_tip of each tip (the half-length of a crack with two
    tips, the length of one with one), so that the domain keeps its size in metres as
    the mesh is refined (``ElasticModel.sif_domain_radius``); ``tip_radius_factor``: the
    tip enrichment radius in tip elements, at most half the crack scale
    (``kinds.TipBranch.radius``; default ``kinds.TIP_RADIUS_FACTOR``, 8); ``tip_levels``, ``tip_grading``: the graded sub-cell fan
    around a tip (``cut.CutOptions``); ``cavity_levels``: bisections of a cavity-cut
    cell before its boundary chords; ``residual_aperture`` (m): the hydraulic aperture
    of closed walls in the flow law; ``stabilization``: β of the pressure stabilisation
    β h³/E′ (``lubrication.fluid_terms``)."""

    quadrature_degree: Annotated[StrictInt, Field(ge=2, le=16)] = 8
    sif_radius: Positive | None = None
    tip_radius_factor: Annotated[Num, Field(ge=1, le=50)] | None = None
    tip_levels: Annotated[StrictInt, Field(ge=0, le=6)] = 2
    tip_grading: Annotated[Num, Field(gt=0, lt=1)] = 0.3
    cavity_levels: Annotated[StrictInt, Field(ge=0, le=6)] = 2
    residual_aperture: Annotated[Num, Field(gt=0, le=1e-3)] = 1e-7
    stabilization: NonNegative = 10.0


class HFContact(_Section):
    """``[hf_contact]``: contact of closed hydraulic-fracture faces (Eqs. (10), (11),
    ``forms.contact``): friction angle (degrees), cohesion c_f (Pa), penalties k_N, k_T
    (Pa/m). Defaults: φ_f = 30°, c_f = 0 (a fresh fracture has no cohesion),
    k_N = 100 E'/h_min (the normal penalty of the fluid-driven model), k_T = k_N/100."""

    UNIT_KEYS = {"cf_MPa": ("cf", "1e6", "MPa", "Pa"),
                 "kN_GPa_per_m": ("kN", "1e9", "GPa/m", "Pa/m"),
                 "kT_GPa_per_m": ("kT", "1e9", "GPa/m", "Pa/m")}
    phi_f_deg: Annotated[Num, Field(ge=0, lt=90)] = 30.0
    cf: NonNegative = 0.0
    kN: Positive | None = None
    kT: Positive | None = None


class Cavity(_Section):
    """``[[cavity]]``: an empty (traction-free) circular or elliptical void, as a level set."""

    center: Point
    radius: Positive | None = None
    semi_axes: Annotated[tuple[Positive, Positive],
                         _pair_validator("[A, B], two semi-axes in m")] | None = None
    angle_deg: Num = 0.0

    @model_validator(mode="after")
    def _check(self):
        issues = []
        if (self.radius is None) == (self.semi_axes is None):
            issues.append(((), "give either `radius` (circle) or `semi_axes` = [A, B] (ellipse)"))
        if self.radius is not None and "angle_deg" in self.model_fields_set:
            issues.append((("angle_deg",), "only for an ellipse (`semi_axes`)"))
        if issues:
            raise _Issues(issues)
        return self

    @property
    def axes(self) -> tuple[float, float]:
        """Semi-axes (A, B) in m; (r, r) for a circle."""
        return (self.radius, self.radius) if self.radius is not None else self.semi_axes


class Fluid(_Section):
    """``[fluid]``: Newtonian fluid and Carter leak-off; ``Q_inj`` (at
    ``injection_point``) is the shorthand of one constant-rate ``[[injection]]``;
    ``fill_natural_fractures``: the fluid of an HF arrested on an NF enters the NF once
    its pressure exceeds the NF's normal stress (off: the paper's setting)."""

    mu: Positive
    Q_inj: Positive | None = None
    C_L: NonNegative = 0.0
    injection_point: Point | None = None
    fill_natural_fractures: StrictBool = False


def _midpoint(points) -> tuple[float, float]:
    """The point at half the arc length of a polyline."""
    seg = [math.dist(a, b) for a, b in zip(points[:-1], points[1:])]
    half, run = 0.5 * sum(seg), 0.0
    for (a, b), L in zip(zip(points[:-1], points[1:]), seg):
        if run + L >= half and L > 0:
            t = (half - run) / L
            return (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
        run += L
    return tuple(points[-1])


class Proppant(_Section):
    """``[proppant]``: the pack a stage leaves when it stops pumping (Section 4.2):
    propped width w_p = w_o·c/η of the opening w_o at the end of pumping; the faces
    resist closure below w_p with the penalty ``stiffness`` (Pa/m; default: the contact
    penalty of HF faces)."""

    concentration: Annotated[Num, Field(gt=0, lt=1)] = 0.3
    packing: Annotated[Num, Field(gt=0, le=1)] = 0.74
    stiffness: Positive | None = None

    @model_validator(mode="after")
    def _check(self):
        if self.packing <= self.concentration:
            raise _Issues([(("packing",), f"must be above the concentration {self.concentration} (a pack is "
                                          f"denser than the slurry; got {self.packing})")])
        return self


class Stage(_Section):
    """``[[stage]]``: the fracture ``crack`` (index of a ``[[crack]]``, an HF) pumped at
    ``point`` (default: its midpoint) at ``rate`` for ``duration`` (s) or until ``volume``
    (m²) is injected; stages are pumped one after the other, and each is propped
    (``[proppant]``) and drained when its pumping ends."""

    name: Annotated[StrictStr, AfterValidator(_check_name)] | None = None
    crack: Annotated[StrictInt, Field(ge=0)]
    point: Point | None = None
    rate: Positive
    duration: Positive | None = None
    volume: Positive | None = None

    @model_validator(mode="after")
    def _check(self):
        if (self.duration is None) == (self.volume is None):
            raise _Issues([((), "give exactly one of `duration` and `volume`")])
        return self

    @property
    def time(self) -> float:
        """How long the stage pumps (s)."""
        return self.duration if self.duration is not None else self.volume / self.rate


class Injection(_Section):
    """``[[injection]]``: fluid pumped at ``point`` (on an HF crack) at a constant ``rate``
    or by a ``schedule`` of [t_start (s), rate (m²/s)] pairs (piecewise constant, t from 0,
    increasing; a rate of 0 is a shut-in), until ``end`` (s)."""

    name: Annotated[StrictStr, AfterValidator(_check_name)] | None = None
    point: Point
    rate: Positive | None = None
    schedule: Annotated[tuple[tuple[float, float], ...], Field(min_length=1)] | None = None
    end: Positive | None = None

    @model_validator(mode="after")
    def _check(self):
        issues = []
        if (self.rate is None) == (self.schedule is None):
            issues.append(((), "give exactly one of `rate` and `schedule`"))
        if self.schedule is not None:
            times = [t for t, _ in self.schedule]
            if times[0] != 0.0:
                issues.append((("schedule", 0), f"the first time must be 0 (got {_fmt(times[0])})"))
            for i in range(1, len(times)):
                if not times[i] > times[i - 1]:
                    issues.append((("schedule", i), f"times must increase (got {_fmt(times[i])} after "
                                                    f"{_fmt(times[i - 1])})"))
            for i, (_, q) in enumerate(self.schedule):
                if not (math.isfinite(q) and q >= 0):
                    issues.append((("schedule", i), f"rates must be finite and >= 0 (got {_fmt(q)})"))
            if self.end is not None and not self.end > times[-1]:
                issues.append((("end",), f"must come after the last schedule time {_fmt(times[-1])} "
                                         f"(got {_fmt(self.end)})"))
        if issues:
            raise _Issues(issues)
        return self

    def times_rates(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The schedule as (times, rates)."""
        if self.schedule is None:
            return (0.0,), (self.rate,)
        return tuple(t for t, _ in self.schedule), tuple(q for _, q in self.schedule)


class Propagation(_Section):
    """``[propagation]``: fixed tip increment per step and the step control.

    ``tip_asymptote`` (fluid-driven runs): the propagation condition, ``"lefm"``
    (K_e = K_IC, the paper's) or ``"universal"`` (the aperture at ``tip_distance``
    tip-element sizes behind the tip matches the universal HF tip asymptote at the
    tip speed; see ``dolfrac.asymptote``); ``"auto"``: universal unless the
    dimensionless toughness K_m ≥ 4 (toughness-dominated). ``start``: from the
    closed initial HF at t = 0, or ``"moving"``, from the initial HF already
    propagating as the M-vertex KGD of its length (``hydraulic.moving_start``).
    ``reinitiate`` (quasi-static runs): a tip that runs into a cavity starts a new crack
    on the cavity's wall where the hoop stress is largest, if it exceeds ``[material]
    T0`` (``driver.loop._reinitiate``). ``stop_past_cavities``: end the run once every active tip lies beyond every
    cavity along its direction of growth (``propagation.past_cavities``). ``dt_tol``:
    how close to critical (|ratio − 1|) a step's tips are brought; ``dt_growth``: the
    largest ratio of a step's Δt to the previous one (a sub-critical step at that
    bound is "capped": the next step tries ``dt_growth`` times longer)."""

    increment: Positive
    max_steps: Annotated[StrictInt, Field(ge=1)] = 40
    control: Literal["toughness", "mass-balance"] = "toughness"
    tip_asymptote: Literal["auto", "lefm", "universal"] = "auto"
    tip_distance: Annotated[Num, Field(gt=0)] = 2.0
    start: Literal["closed", "moving"] = "closed"
    stop_past_cavities: StrictBool = False
    reinitiate: StrictBool = False
    dt_tol: Annotated[Num, Field(gt=0, lt=1)] = 0.003
    dt_growth: Annotated[Num, Field(gt=1)] = 4.0


_PREFIX_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
_OPTION_RE = re.compile(r"[A-Za-z0-9_]+")
# PETSc options (full name, prefix included) whose value is a viewer: where to print.
_VIEWER_OPTION_RE = re.compile(r"(^|_)view($|_)|monitor|_reason$|viewer|^log_")
# ... and options whose value is a file or folder name.
_PATH_OPTION_RE = re.compile(r"(file|filename|dir|dirname|directory)$")
_VIEWER_RULE = ("PETSc viewers and monitors may only print to the terminal (true, \"\", "
                "\"::ascii_info_detail\") or draw: dolfrac writes files only into the output folder")


def _viewer_problem(value) -> str | None:
    """Why the viewer option value ``value`` would write a file (or is not a viewer), or
    None if each of its comma-separated viewers prints to the terminal or draws."""
    if value is False:
        return "false does not turn a PETSc viewer off (leave the option out)"
    for viewer in str(value).split(","):
        kind, name = (viewer.split(":") + ["", ""])[:2]
        if kind in ("", "ascii") and name in ("", "stdout", "stderr"):
            continue
        if kind == "draw" and name in ("", "x", "null"):
            continue
        if name:
            return f"{_short(str(value))} writes to the file {_short(name)}"
        return f"{_short(str(value))} is not the terminal or a draw window"
    return None


def _petsc_option_issues(key: str, value, prefix: str) -> list:
    """Problems of one PETSc option (name without '-', set under ``prefix``)."""
    issues = []
    if key.startswith("-"):
        issues.append(f"write the option without the leading '-' ({_short(key.lstrip('-'))})")
    elif not _OPTION_RE.fullmatch(key):
        issues.append("must be a PETSc option name (letters, digits, '_'); "
                      "write dotted names flat, e.g. snes_rtol")
    if not isinstance(value, (str, bool, int, float)):
        return issues + [f"must be a string, number or boolean (got {_show(value)})"]
    if isinstance(value, float) and not math.isfinite(value):
        return issues + [f"must be finite (got {value!r})"]
    name = prefix + key
    if _PATH_OPTION_RE.search(name):
        issues.append("names a file or folder: dolfrac writes files only into the output "
                      "folder, and reads no PETSc options file")
    elif _VIEWER_OPTION_RE.search(name) and (problem := _viewer_problem(value)):
        issues.append(f"{problem}; {_VIEWER_RULE}")
    return issues


class Solver(_Section):
    """``[solver]``: PETSc options (set under ``prefix``) for dolfrac's solvers.

    A viewer or monitor option (``*_view``, ``*_view_*``, ``*monitor*``, ``*_reason``,
    ``log_*``, ``*viewer*``) may only print to the terminal or draw; ``true`` is stored
    as ``""`` (PETSc reads a bare option as "to the terminal", ``true`` as a viewer
    type). Options naming a file or folder (``*file``, ``*dir``, ...) are refused."""

    petsc_options: dict[str, Any] = Field(default_factory=dict)
    prefix: StrictStr = "dolfrac_"

    @classmethod
    def _defaults(cls, data):
        prefix, options = data.get("prefix", "dolfrac_"), data.get("petsc_options")
        if isinstance(prefix, str) and isinstance(options, Mapping):
            data["petsc_options"] = {
                k: "" if v is True and _VIEWER_OPTION_RE.search(prefix + str(k)) else v
                for k, v in options.items()}
        return data

    @model_validator(mode="after")
    def _check(self):
        issues = []
        if not _PREFIX_RE.fullmatch(self.prefix):
            issues.append((("prefix",), f"must be letters, digits and '_', starting with a "
                                        f"letter (got {_short(self.prefix)})"))
        for key, value in self.petsc_options.items():
            issues += [(("petsc_options", key), msg)
                       for msg in _petsc_option_issues(key, value, self.prefix)]
        if issues:
            raise _Issues(issues)
        return self


FieldName = Literal["sxx", "syy", "sxy", "vm", "s1", "ux", "uy"]  # as dolfrac.plot.FIELDS


class Output(_Section):
    """``[output]``: which files to write besides summary.json. ``field``: what
    field.png shows (stress per cell in MPa, compression positive in hydraulic runs;
    displacement in mm; default σyy, u_y for propagation runs); ``view`` = [xmin, ymin,
    xmax, ymax] (m): the window of field.png, and where summary.json's ``field_range``
    (the field's min and max at the last step) is taken (default: everywhere)."""

    xdmf: StrictBool = True
    figure: StrictBool = True
    field: FieldName | None = None
    view: tuple[Num, Num, Num, Num] | None = None

    @model_validator(mode="after")
    def _check_view(self):
        if self.view is not None and not (self.view[0] < self.view[2] and self.view[1] < self.view[3]):
            raise _Issues([(("view",), f"must be [xmin, ymin, xmax, ymax] with xmin < xmax and ymin < ymax "
                                       f"(got {list(self.view)})")])
        return self


# --------------------------------------------------------------------- geometry checks
def _ellipse_boundary(cav: Cavity, n: int = 2048):
    (cx, cy), (a, b) = cav.center, cav.axes
    t = math.radians(cav.angle_deg)
    c, s = math.cos(t), math.sin(t)
    for k in range(n):
        u = 2 * math.pi * k / n
        x, y = a * math.cos(u), b * math.sin(u)
        yield (cx + c * x - s * y, cy + s * x + c * y)


def _inside_ellipse(cav: Cavity, p) -> bool:
    """p in the closed ellipse."""
    (cx, cy), (a, b) = cav.center, cav.axes
    t = math.radians(cav.angle_deg)
    dx, dy = p[0] - cx, p[1] - cy
    x = math.cos(t) * dx + math.sin(t) * dy
    y = -math.sin(t) * dx + math.cos(t) * dy
    return (x / a) * (x / a) + (y / b) * (y / b) <= 1.0 + 1e-12


def _on_ellipse(cav: Cavity, p) -> bool:
    """p on the ellipse boundary (within round-off): a point there is in the solid."""
    (cx, cy), (a, b) = cav.center, cav.axes
    t = math.radians(cav.angle_deg)
    dx, dy = p[0] - cx, p[1] - cy
    x = math.cos(t) * dx + math.sin(t) * dy
    y = -math.sin(t) * dx + math.cos(t) * dy
    return abs((x / a) * (x / a) + (y / b) * (y / b) - 1.0) <= 1e-12


def _half_extents(cav: Cavity) -> tuple[float, float]:
    """Half width and half height of the (rotated) ellipse's bounding box."""
    (a, b), t = cav.axes, math.radians(cav.angle_deg)
    return (math.hypot(a * math.cos(t), b * math.sin(t)),
            math.hypot(a * math.sin(t), b * math.cos(t)))


def _overlaps_circle(cav: Cavity, center, r: float) -> bool:
    if cav.radius is not None:
        return math.dist(cav.center, center) <= cav.radius + r
    if _inside_ellipse(cav, center):
        return True
    return min(math.dist(p, center) for p in _ellipse_boundary(cav)) <= r


def _overlaps(a: Cavity, b: Cavity) -> bool:
    if math.dist(a.center, b.center) > max(a.axes) + max(b.axes):
        return False
    if b.radius is not None:
        return _overlaps_circle(a, b.center, b.radius)
    if a.radius is not None:
        return _overlaps_circle(b, a.center, a.radius)
    return (_inside_ellipse(a, b.center) or _inside_ellipse(b, a.center)
            or any(_inside_ellipse(b, p) for p in _ellipse_boundary(a))
            or any(_inside_ellipse(a, p) for p in _ellipse_boundary(b)))


def _segment_enters(p, q, bounds, tol) -> bool:
    """Does segment p-q have a part strictly inside the rectangle? (Liang-Barsky clip)."""
    x0, y0, x1, y1 = bounds[0] + tol, bounds[1] + tol, bounds[2] - tol, bounds[3] - tol
    t0, t1 = 0.0, 1.0
    dx, dy = q[0] - p[0], q[1] - p[1]
    for d, lo, hi, v in ((dx, x0, x1, p[0]), (dy, y0, y1, p[1])):
        if d == 0:
            if not (lo < v < hi):
                return False
            continue
        ta, tb = (lo - v) / d, (hi - v) / d
        t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
    return t1 > t0


class _Domain:
    """The meshed rectangle and its meshed holes ((name, centre, radius), ``Mesh.holes``),
    with the tolerance of the point checks (1e-12 of the domain size)."""

    def __init__(self, bounds, holes):
        self.bounds, self.holes = bounds, list(holes)
        x0, y0, x1, y1 = bounds
        self.width, self.height = x1 - x0, y1 - y0
        self.tol = 1e-12 * max(self.width, self.height)
        self.text = _dom(bounds)

    def strictly_inside(self, p) -> bool:
        x0, y0, x1, y1 = self.bounds
        t = self.tol
        return x0 + t < p[0] < x1 - t and y0 + t < p[1] < y1 - t

    def in_closed(self, p) -> bool:
        x0, y0, x1, y1 = self.bounds
        t = self.tol
        return x0 - t <= p[0] <= x1 + t and y0 - t <= p[1] <= y1 + t

    def near(self, p) -> bool:
        """Within half the domain's width (x) and height (y) of it: an edge-crack end."""
        x0, y0, x1, y1 = self.bounds
        dx, dy = 0.5 * self.width + self.tol, 0.5 * self.height + self.tol
        return x0 - dx <= p[0] <= x1 + dx and y0 - dy <= p[1] <= y1 + dy

    def hole_at(self, p) -> int | None:
        """The index of the hole that p lies strictly inside, or None."""
        return next((i for i, (_, c, r) in enumerate(self.holes) if math.dist(p, c) < r - self.tol), None)

    def in_hole(self, p) -> bool:
        return self.hole_at(p) is not None

    def hole_text(self, i: int) -> str:
        name, c, r = self.holes[i]
        what = "the wellbore hole" if name == "wellbore" else f"hole {name!r}"
        return f"{what} (centre {_pt(c)}, radius {_fmt(r)})"


def _crack_point_issues(domain: _Domain, points, loc) -> list:
    """Interior points strictly inside the domain and outside the wellbore hole; end points
    within half the domain size of it (edge-crack mouths); every segment enters the domain."""
    issues, n = [], len(points)
    for j, p in enumerate(points):
        where = loc + (j,)
        if j in (0, n - 1):
            if not domain.near(p):
                issues.append((where, f"end point {_pt(p)} lies too far outside the domain "
                                      f"{domain.text} (an edge-crack end may lie on or outside the "
                                      f"boundary by at most half the domain size)"))
        elif not domain.strictly_inside(p):
            side = "on the boundary of" if domain.in_closed(p) else "outside"
            issues.append((where, f"point {_pt(p)} lies {side} the domain {domain.text} "
                                  f"(only an end point of an edge crack may)"))
        elif domain.in_hole(p):
            issues.append((where, f"point {_pt(p)} lies inside {domain.hole_text(domain.hole_at(p))}; only "
                                  f"an end point may (a crack starts at the wall)"))
    for j in range(n - 1):
        if not _segment_enters(points[j], points[j + 1], domain.bounds, domain.tol):
            issues.append((loc, f"segment {j} ({_pt(points[j])} to {_pt(points[j + 1])}) lies "
                                f"outside the domain {domain.text}"))
    return issues


_PAIR_BLOCK = 1 << 20  # segment pairs tested at once by _meeting_segments


def _point_segment_distance(p, a, b):
    """Distances (k,) from points p (k, 2) to segments a-b (k, 2), (k, 2)."""
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
    return np.hypot(*(a + t[:, None] * d - p).T)


def _meeting_segments(P, Q, tol: float) -> tuple[int, int] | None:
    """The first pair (segment of polyline P, segment of Q) that cross or come within
    ``tol`` of each other, or None. Vectorised, in blocks of segment pairs; only pairs
    whose bounding boxes overlap are tested exactly."""
    p0, p1, q0, q1 = P[:-1], P[1:], Q[:-1], Q[1:]
    plo, phi = np.minimum(p0, p1) - tol, np.maximum(p0, p1) + tol
    qlo, qhi = np.minimum(q0, q1), np.maximum(q0, q1)
    rows = max(1, _PAIR_BLOCK // len(q0))
    for start in range(0, len(p0), rows):
        blk = slice(start, start + rows)
        boxes = np.all((plo[blk, None] <= qhi[None]) & (qlo[None] <= phi[blk, None]), axis=2)
        a, b = np.nonzero(boxes)
        a += start
        if not len(a):
            continue
        A0, A1, B0, B1 = p0[a], p1[a], q0[b], q1[b]

        def side(o, e, x):  # sign of the cross product (e - o) x (x - o)
            return np.sign((e[:, 0] - o[:, 0]) * (x[:, 1] - o[:, 1])
                           - (e[:, 1] - o[:, 1]) * (x[:, 0] - o[:, 0]))

        cross = ((side(A0, A1, B0) * side(A0, A1, B1) < 0)
                 & (side(B0, B1, A0) * side(B0, B1, A1) < 0))
        near = np.minimum.reduce([_point_segment_distance(B0, A0, A1), _point_segment_distance(B1, A0, A1),
                                  _point_segment_distance(A0, B0, B1), _point_segment_distance(A1, B0, B1)])
        hit = np.nonzero(cross | (near <= tol))[0]
        if len(hit):
            return int(a[hit[0]]), int(b[hit[0]])
    return None


def crossing_cracks(case) -> list[tuple[int, int, int, int]]:
    """Pairs of cracks that cross or touch (a segment of one crosses a segment of the
    other, or comes within the point tolerance of the case checks, e.g. one crack's end
    on another): ``(i, j, segment of crack i, segment of crack j)`` with i < j, one per
    pair. ``junction_issues`` says which of them are junctions the model takes."""
    tol = _Domain(case.domain_bounds(), case.mesh.holes()).tol
    polylines = [np.asarray(c.points, dtype=float) for c in case.crack]
    lo = [p.min(axis=0) - tol for p in polylines]
    hi = [p.max(axis=0) + tol for p in polylines]
    out = []
    for j in range(len(polylines)):
        for i in range(j):
            if np.all(lo[i] <= hi[j]) and np.all(lo[j] <= hi[i]):
                pair = _meeting_segments(polylines[i], polylines[j], tol)
                if pair is not None:
                    out.append((i, j, *pair))
    return out


def junction_issues(case, i: int, j: int, si: int, sj: int) -> list[tuple[tuple, str]]:
    """Why cracks i < j, which meet at segments si, sj (``crossing_cracks``), cannot be
    modelled, as (location, message) pairs (none for a T- or X-junction, ``xfem.geometry
    .crack_junctions``): ends that meet, cracks that touch or overlap without a junction
    point, and junctions more acute than ``MIN_JUNCTION_DEG`` (the sub-domains of the
    junction enrichment J of Eq. (7) would be slivers a few cells long)."""
    from dolfrac.xfem.geometry import MIN_JUNCTION_DEG, Crack as GeoCrack, crack_junctions, junction_angle

    where = f"segment {sj} of crack[{j}] meets segment {si} of crack[{i}]"
    cracks = [GeoCrack(np.asarray(case.crack[k].points, float)) for k in (i, j)]
    try:
        found = crack_junctions(cracks)
    except ValueError:
        return [(("crack", j), f"an end of crack[{j}] meets an end of crack[{i}] ({where}): crack ends may not "
                               f"meet (give them as one polyline)")]
    if not found:
        return [(("crack", j), f"touches or overlaps crack[{i}] without crossing it or ending on it ({where}): "
                               f"move it apart, or end it exactly on crack[{i}] (a T-junction)")]
    out = []
    for jn in found:
        angle = junction_angle(cracks, jn)
        if angle < MIN_JUNCTION_DEG:
            out.append((("crack", j, "points"), f"meets crack[{i}] at {_pt(jn.point)} at {angle:.1f}°: junctions "
                                                f"more acute than {MIN_JUNCTION_DEG:g}° are not modelled"))
    return out


# ------------------------------------------------------------------------------ case
class Case(_Section):
    """A whole case file. Tables map to fields of the same name ([[crack]] -> ``crack``)."""

    case: CaseInfo
    mesh: Mesh
    material: Material
    insitu: InSitu = Field(default_factory=InSitu)
    traction: tuple[Traction, ...] = ()
    load: tuple[Load, ...] = ()
    bc: tuple[BC, ...] = ()
    crack: tuple[Crack, ...] = ()
    cavity: tuple[Cavity, ...] = ()
    fluid: Fluid | None = None
    injection: tuple[Injection, ...] = ()
    stage: tuple[Stage, ...] = ()
    proppant: Proppant = Field(default_factory=Proppant)
    propagation: Propagation | None = None
    hf_contact: HFContact = Field(default_factory=HFContact)
    probe: tuple[Probe, ...] = ()
    numerics: Numerics = Field(default_factory=Numerics)
    solver: Solver = Field(default_factory=Solver)
    output: Output = Field(default_factory=Output)

    @property
    def name(self) -> str:
        return self.case.name

    @property
    def kind(self) -> str:
        return self.case.kind

    def domain_bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the meshed rectangle (m), without running gmsh."""
        return self.mesh.bounds()

    def wellbore(self) -> tuple[tuple[float, float], float] | None:
        """((cx, cy), radius) of the meshed wellbore hole, or None if the mesh has none."""
        return self.mesh.hole()

    def holes(self) -> list[tuple[str, tuple[float, float], float]]:
        """(boundary name, (cx, cy), radius) of every meshed hole (``Mesh.holes``)."""
        return self.mesh.holes()

    def probe_names(self) -> list[str]:
        """The name of every ``[[probe]]``: its ``name``, else ``probe<i>``."""
        return [p.name or f"probe{i}" for i, p in enumerate(self.probe)]

    def injection_point(self) -> tuple[float, float]:
        """``fluid.injection_point`` if given, else the wellbore centre, else (0, 0)."""
        if self.fluid is not None and self.fluid.injection_point is not None:
            return self.fluid.injection_point
        hole = self.wellbore()
        return hole[0] if hole is not None else (0.0, 0.0)

    def stage_times(self) -> list[tuple[float, float]]:
        """(start, end) (s) of each ``[[stage]]``, pumped one after the other."""
        out, t = [], 0.0
        for st in self.stage:
            out.append((t, t + st.time))
            t += st.time
        return out

    def injections(self) -> list[tuple[str, str, tuple[float, float], tuple, tuple, float]]:
        """Every injection point as (field path, name, point, times, rates, end): the
        ``[[stage]]`` tables (each pumping from the end of the previous one), the
        ``[[injection]]`` tables, or the ``[fluid]`` shorthand (``Q_inj`` at
        ``injection_point``, named "inj")."""
        if self.stage:
            out = []
            for i, (st, (t0, t1)) in enumerate(zip(self.stage, self.stage_times())):
                c = self.crack[st.crack].points if st.crack < len(self.crack) else ((0.0, 0.0), (0.0, 0.0))
                point = st.point if st.point is not None else _midpoint(c)
                times, rates = ((0.0,), (st.rate,)) if t0 == 0.0 else ((0.0, t0), (0.0, st.rate))
                out.append((f"stage[{i}]", st.name or f"stage{i + 1}", point, times, rates, t1))
            return out
        if self.injection:
            return [(f"injection[{i}]", inj.name or f"inj{i}", inj.point, *inj.times_rates(),
                     inj.end if inj.end is not None else math.inf) for i, inj in enumerate(self.injection)]
        if self.fluid is not None and self.fluid.Q_inj is not None:
            return [("fluid", "inj", self.injection_point(), (0.0,), (self.fluid.Q_inj,), math.inf)]
        return []
    def _boundary_issues(self) -> list:
        """Each [[traction]] and [[bc]] boundary is a side or a meshed hole of the mesh."""
        issues, holes = [], [name for name, _, _ in self.holes()]
        for name, items in (("traction", self.traction), ("bc", self.bc)):
            for i, item in enumerate(items):
                b = item.boundary
                if b is None or b in SIDES or b in holes:
                    continue
                if b == "wellbore":
                    msg = f"generator {self.mesh.generator!r} has no wellbore hole"
                    if holes:
                        msg += f" (its holes are {', '.join(map(repr, holes))})"
                else:
                    msg = (f"must be one of {', '.join(map(repr, (*SIDES, *holes)))} (got {_short(b)})" if holes
                           or self.mesh.generator == "plate_with_holes" else
                           f"must be one of {', '.join(map(repr, BOUNDARIES))} (got {_short(b)})")
                issues.append(((name, i, "boundary"), msg))
        return issues

    def _point_issues(self, domain: _Domain) -> list:
        """[[load]] and [[probe]] points lie in the closed domain, outside holes and cavities
        (a probe line's ends too; its samples inside a hole or cavity are written as
        NaN); a load is not on a crack (which side would it push?); the probe names are
        distinct and the lines have at most MAX_PROBE_SAMPLES samples together."""
        issues = []

        def where(p):
            if not domain.in_closed(p):
                return f"lies outside the domain {domain.text}"
            if domain.in_hole(p):
                return f"lies inside {domain.hole_text(domain.hole_at(p))}"
            k = next((k for k, c in enumerate(self.cavity) if _inside_ellipse(c, p) and not _on_ellipse(c, p)), None)
            return None if k is None else f"lies inside cavity[{k}]"

        for i, load in enumerate(self.load):
            problem = where(load.point)
            if problem is None:
                tol = 1e-9 * max(domain.width, domain.height)
                k = next((k for k, c in enumerate(self.crack) if min(
                    _point_segment_distance(np.asarray([load.point] * (len(c.points) - 1)), np.asarray(c.points[:-1]),
                                            np.asarray(c.points[1:]))) <= tol), None)
                problem = None if k is None else f"lies on crack[{k}]: a force on a crack face has no side; move it off"
            if problem:
                issues.append((("load", i, "point"), f"point {_pt(load.point)} {problem}"))
        for i, probe in enumerate(self.probe):
            for loc, p in ([(("point",), probe.point)] if probe.point is not None else
                           [(("line", j), q) for j, q in enumerate(probe.line)]):
                problem = where(p)
                if problem:
                    issues.append((("probe", i) + loc, f"point {_pt(p)} {problem}"))
        names = self.probe_names()
        for i, name in enumerate(names):
            if name in names[:i]:
                issues.append((("probe", i, "name"), f"{name!r} already names probe[{names.index(name)}]"))
        samples = sum(p.n for p in self.probe if p.line is not None)
        if samples > MAX_PROBE_SAMPLES:
            issues.append((("probe",), f"the probe lines have {samples} sample points in total; at most "
                                       f"{MAX_PROBE_SAMPLES} are allowed"))
        return issues

    @model_validator(mode="after")
    def _check_case(self):
        issues: list = []
        kind = self.case.kind
        if not self.bc:
            issues.append((("bc",), "at least one boundary condition is required "
                                    "(add a [[bc]] table)"))
        if kind in ("propagation", "hydraulic") and self.propagation is None:
            issues.append((("propagation",), f"required for kind = {kind!r} "
                                             "(a [propagation] table with `increment`)"))
        if kind == "hydraulic" and self.fluid is None:
            issues.append((("fluid",), "required for kind = 'hydraulic' "
                                       "(a [fluid] table with `mu` and `Q_inj`)"))
        if self.propagation is not None and self.propagation.reinitiate and kind != "propagation":
            issues.append((("propagation", "reinitiate"), "only for kind = 'propagation' (quasi-static): in a "
                                                          "fluid-driven run the fluid would first fill the cavity, "
                                                          "which is not modelled"))
        if self.fluid is not None and self.fluid.Q_inj is not None and self.injection:
            issues.append((("fluid", "Q_inj"), "give [[injection]] tables or [fluid] Q_inj, not both"))
        if self.stage:
            if kind != "hydraulic":
                issues.append((("stage",), "[[stage]] tables need kind = 'hydraulic'"))
            if self.injection or (self.fluid is not None and self.fluid.Q_inj is not None):
                issues.append((("stage",), "give [[stage]] tables, or [[injection]] / [fluid] Q_inj, not both"))
            seen: dict[int, int] = {}
            for i, st in enumerate(self.stage):
                if st.crack >= len(self.crack) or self.crack[st.crack].kind != "HF":
                    issues.append((("stage", i, "crack"), f"must be the index of an HF [[crack]] (0 to "
                                                         f"{len(self.crack) - 1}; got {st.crack})"))
                elif st.crack in seen:
                    issues.append((("stage", i, "crack"), f"crack {st.crack} is already stage[{seen[st.crack]}]'s"))
                seen.setdefault(st.crack, i)
        elif kind == "hydraulic" and self.fluid is not None and not self.injections():
            issues.append((("fluid", "Q_inj"), "required for kind = 'hydraulic' without [[injection]] tables"))
        names: dict[str, int] = {}
        table = "stage" if self.stage else "injection"
        for i, (_, name, point, *_) in enumerate(self.injections() if (self.injection or self.stage) else ()):
            if name in names:
                issues.append(((table, i, "name"), f"{name!r} is also {table}[{names[name]}]'s name"))
            names.setdefault(name, i)
        if kind in ("propagation", "hydraulic") and not self.crack:
            issues.append((("crack",), f"kind = {kind!r} needs at least one [[crack]]"))
        elif kind == "hydraulic" and not any(c.kind == "HF" for c in self.crack):
            issues.append((("crack",), "kind = 'hydraulic' needs at least one crack "
                                       "with kind = 'HF'"))
        if kind == "hydraulic" and self.mesh.generator == "plate_with_holes":
            issues.append((("mesh", "generator"), "'plate_with_holes' is for static and propagation cases "
                                                  "(a fluid-driven case takes its wellbore from "
                                                  "'plate_with_hole' or 'base_case')"))
        if kind == "hydraulic" and self.load:
            issues.append((("load",), "point forces are for static and propagation cases (the fluid-driven "
                                      "model does not take them yet)"))
        domain = _Domain(self.domain_bounds(), self.holes())
        dom = domain.text
        issues += self._boundary_issues()
        first: dict[str, int] = {}
        for i, t in enumerate(self.traction):
            if t.boundary in first:
                issues.append((("traction", i, "boundary"),
                               f"{t.boundary!r} already has a traction (traction[{first[t.boundary]}])"))
            first.setdefault(t.boundary, i)
        for i, bc in enumerate(self.bc):
            if bc.point is not None:
                if not domain.in_closed(bc.point):
                    issues.append((("bc", i, "point"), f"point {_pt(bc.point)} lies outside the "
                                                       f"domain {dom}"))
                elif domain.in_hole(bc.point) or any(_inside_ellipse(c, bc.point) and not
                                                     _on_ellipse(c, bc.point) for c in self.cavity):
                    issues.append((("bc", i, "point"), f"point {_pt(bc.point)} lies inside a "
                                                       f"hole or cavity"))
        issues += self._point_issues(domain)
        # Cracks: inside the domain (see _crack_point_issues), not too many points, apart.
        for k, crack in enumerate(self.crack):
            issues += _crack_point_issues(domain, crack.points, ("crack", k, "points"))
        total = sum(len(c.points) for c in self.crack)
        if total > MAX_CRACK_POINTS:
            issues.append((("crack",), f"the cracks have {total} points in total; at most "
                                       f"{MAX_CRACK_POINTS} are allowed"))
        else:
            issues += [issue for i, j, si, sj in crossing_cracks(self) for issue in junction_issues(self, i, j, si, sj)]
        # Cavities: inside the domain, away from the wellbore and from each other.
        x0, y0, x1, y1 = domain.bounds
        for i, cav in enumerate(self.cavity):
            (cx, cy), (ex, ey) = cav.center, _half_extents(cav)
            if not (x0 < cx - ex and cx + ex < x1 and y0 < cy - ey and cy + ey < y1):
                issues.append((("cavity", i),
                               f"is not fully inside the domain {dom}: it spans "
                               f"[{_fmt(cx - ex)}, {_fmt(cx + ex)}] x [{_fmt(cy - ey)}, "
                               f"{_fmt(cy + ey)}]"))
            for name, c, r in self.holes():
                if not _overlaps_circle(cav, c, r):
                    continue
                what = "the wellbore" if name == "wellbore" else f"hole {name!r}"
                if cav.radius is not None:
                    detail = (f": centre distance {_fmt(math.dist(cav.center, c))} m must "
                              f"exceed cavity radius {_fmt(cav.radius)} m + {'wellbore' if name == 'wellbore' else 'hole'} "
                              f"radius {_fmt(r)} m")
                else:
                    detail = f" (centre {_pt(c)}, radius {_fmt(r)} m)"
                issues.append((("cavity", i), f"overlaps {what}{detail}"))
            for j in range(i):
                if _overlaps(cav, self.cavity[j]):
                    issues.append((("cavity", i), f"overlaps cavity[{j}]"))
        if self.fluid is not None and self.fluid.injection_point is not None:
            if not domain.in_closed(self.fluid.injection_point):
                issues.append((("fluid", "injection_point"),
                               f"point {_pt(self.fluid.injection_point)} lies outside the "
                               f"domain {dom}"))
        for i, inj in enumerate(self.injection):
            if not domain.in_closed(inj.point):
                issues.append((("injection", i, "point"), f"point {_pt(inj.point)} lies outside the domain {dom}"))
        if issues:
            raise _Issues(issues)
        return self


# --------------------------------------------------------------------------------- API
def _too_deep(data, limit: int = MAX_NESTING) -> tuple | None:
    """The location of a value nested more than ``limit`` tables/arrays deep in ``data``
    (iteratively: no recursion, and a self-containing dict or list ends here too)."""
    stack = [((), data)]
    while stack:
        loc, value = stack.pop()
        if isinstance(value, Mapping):
            children = ((loc + (str(k),), v) for k, v in value.items())
        elif isinstance(value, (list, tuple)):
            children = ((loc + (i,), v) for i, v in enumerate(value))
        else:
            continue
        if len(loc) >= limit:
            return loc
        stack.extend(children)
    return None


def parse_case(data: Mapping, source: str = "<dict>") -> Case:
    """Validate a case given as a dict (the parsed TOML); raise CaseError on any problem."""
    if not isinstance(data, Mapping):
        raise CaseError("a case must be a table (dict)", source=source)
    deep = _too_deep(data)
    if deep is not None:
        raise CaseError([(_path(deep), f"nested more than {MAX_NESTING} tables/arrays deep")],
                        source=source)
    try:
        return Case.model_validate(dict(data))
    except ValidationError as exc:
        raise CaseError(_convert(exc), source=source) from None


def _read_file(path: Path, limit: int, what: str) -> bytes:
    """The bytes of regular file ``path``, at most ``limit`` of them. A FIFO, device,
    socket or directory is refused before it is opened (opening or reading one could
    block or never end); the file is opened non-blocking all the same."""
    def fail(message):
        return CaseError(message, source=path, what=what)

    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise fail("no such file") from None
    except (OSError, ValueError) as exc:
        raise fail(f"cannot read the file: {getattr(exc, 'strerror', None) or exc}") from None
    if stat.S_ISDIR(info.st_mode):
        raise fail("is a directory, not a file")
    if not stat.S_ISREG(info.st_mode):
        raise fail("is not a regular file (a FIFO, device or socket); give a file")
    size = f"{limit // (1 << 20)} MiB"
    if info.st_size > limit:
        raise fail(f"is {info.st_size} bytes; at most {size} is read")
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        with os.fdopen(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise fail("is not a regular file (a FIFO, device or socket); give a file")
            data = f.read(limit + 1)
    except OSError as exc:
        raise fail(f"cannot read the file: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise fail(f"is larger than {size}, the most that is read")
    return data


def _decode(data: bytes, path: Path, what: str) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CaseError(f"not valid UTF-8 text: {exc}", source=path, what=what) from None


def load_case(path) -> Case:
    """Read and validate a TOML case file (a regular file of at most 1 MiB); raise
    CaseError (naming the file) on any problem."""
    path = Path(path)
    text = _decode(_read_file(path, MAX_CASE_BYTES, "case"), path, "case")
    try:
        data = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer of too many digits
        raise CaseError(f"not valid TOML: {exc}", source=path) from None
    except RecursionError:
        raise CaseError("not valid TOML: tables or arrays nested too deeply", source=path) from None
    except MemoryError:
        raise CaseError("not valid TOML: too large to parse", source=path) from None
    return parse_case(data, source=str(path))


# ---------------------------------------------------------------------- restart states
def read_state(path) -> dict:
    """The JSON object of a restart state file (``OUT/steps/state_XXXX.json``, a regular
    file of at most 64 MiB); CaseError if it cannot be read or is not JSON. Check it
    against the case with :func:`validate_state`."""
    path = Path(path)
    what = "restart state"
    text = _decode(_read_file(path, MAX_STATE_BYTES, what), path, what)
    try:
        data = json.loads(text)
    except ValueError as exc:  # JSONDecodeError, or an integer of too many digits
        raise CaseError(f"not valid JSON: {exc}", source=path, what=what) from None
    except RecursionError:
        raise CaseError("not valid JSON: nested too deeply", source=path, what=what) from None
    if not isinstance(data, dict):
        raise CaseError(f"must be a JSON object with {', '.join(STATE_KEYS)} (got {type(data).__name__})",
                        source=path, what=what)
    return data


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _state_crack_issues(case: Case, k: int, crack) -> list:
    """Problems of ``cracks[k]`` of a restart state, against ``case.crack[k]``."""
    loc = ("cracks", k)
    if not isinstance(crack, Mapping):
        return [(loc, f"must be an object with {', '.join(STATE_CRACK_KEYS)}")]
    issues = [(loc + (key,), "required") for key in STATE_CRACK_KEYS if key not in crack]
    if issues:
        return issues
    try:
        points = Crack.model_validate({"points": crack["points"]}).points
    except ValidationError as exc:
        return [(loc + ((p,) if p else ()), m) for p, m in _convert(exc)]
    domain = _Domain(case.domain_bounds(), case.mesh.holes())
    issues += _crack_point_issues(domain, points, loc + ("points",))
    for key in ("tip_start", "tip_end"):
        if not isinstance(crack[key], bool):
            issues.append((loc + (key,), f"must be true or false (got {_show(crack[key])})"))
    staged = case.kind == "hydraulic" and any(st.crack == k for st in case.stage)
    own = case.crack[k].kind if k < len(case.crack) else "HF"  # a re-initiated crack is an HF
    kinds = (own, "PF") if staged else (own,)  # a stage's fracture is propped
    if case.kind == "hydraulic" and case.fluid.fill_natural_fractures and own == "NF":
        kinds += ("HF",)  # the fluid entered it
    if crack["kind"] not in kinds:
        issues.append((loc + ("kind",), f"must be {' or '.join(map(repr, kinds))}, the kind of crack[{k}] "
                                        f"of the case{' (PF once its stage is propped)' if staged else ''} "
                                        f"(got {_show(crack['kind'])})"))
    state = crack["state"]
    if not (isinstance(state, list) and len(state) == 2 and all(s in TIP_STATES for s in state)):
        issues.append((loc + ("state",), f"must be two of {', '.join(map(repr, TIP_STATES))} "
                                         f"(got {_show(state)})"))
    return issues


def _penetrated_issues(case: Case, penetrated, n_cracks: int) -> list:
    """Problems of the ``penetrated`` list [[crack, end, cavity], ...] of a restart state
    with ``n_cracks`` cracks."""
    if not isinstance(penetrated, list):
        return [(("penetrated",), f"must be an array of [crack, end, cavity] (got {_show(penetrated)})")]
    issues = []
    for i, item in enumerate(penetrated):
        ok = (isinstance(item, list) and len(item) == 3 and all(map(_is_int, item))
              and 0 <= item[0] < n_cracks and item[1] in (0, -1)
              and 0 <= item[2] < len(case.cavity))
        if not ok:
            issues.append((("penetrated", i), f"must be [crack index, end 0 or -1, cavity index] "
                                              f"of the state's {n_cracks} cracks and the case's "
                                              f"{len(case.cavity)} cavities (got {_show(item)})"))
    return issues


def validate_state(case: Case, data) -> None:
    """Check a restart state (``read_state``) against ``case``; CaseError on any problem.

    The state needs the keys of ``STATE_KEYS`` (cracks: ``STATE_CRACK_KEYS``); other keys
    are allowed. The case must have steps (not kind = 'static'); the step lies within
    ``propagation.max_steps``; there is one crack per crack of the case, of its kind,
    with finite points placed as the case checks place crack points."""
    def fail(issues):  # [(loc tuple, message)]
        return CaseError([(_path(loc), m) for loc, m in issues], source="<state>", what="restart state")

    if case.kind == "static":
        raise fail([((), "a static case has no steps to restart from (kind = 'static')")])
    if not isinstance(data, Mapping):
        raise fail([((), f"must be a JSON object with {', '.join(STATE_KEYS)}")])
    missing = [((key,), f"required (a restart state has {', '.join(STATE_KEYS)})")
               for key in STATE_KEYS if key not in data]
    if missing:
        raise fail(missing)
    issues = []
    if data["kind"] != case.kind:
        issues.append((("kind",), f"is the state of a {_show(data['kind'])} run, not of this "
                                  f"{case.kind!r} case"))
    step, max_steps = data["step"], case.propagation.max_steps
    if not (_is_int(step) and 0 <= step <= max_steps):
        issues.append((("step",), f"must be an integer from 0 to propagation.max_steps = "
                                  f"{max_steps} (got {_show(step)})"))
    cracks = data["cracks"]
    more = case.kind == "propagation" and case.propagation.reinitiate  # re-initiated cracks follow the case's
    if not (isinstance(cracks, list) and (len(cracks) >= len(case.crack) if more else len(cracks) == len(case.crack))):
        issues.append((("cracks",), f"must be an array of {len(case.crack)} cracks, one per "
                                    f"crack of the case{' (then the re-initiated ones)' if more else ''} "
                                    f"(got {_show(cracks)})"))
    else:
        for k, crack in enumerate(cracks):
            issues += _state_crack_issues(case, k, crack)
    issues += _penetrated_issues(case, data["penetrated"], len(cracks) if isinstance(cracks, list) else 0)
    if issues:
        raise fail(issues)


# ---------------------------------------------------------- PETSc options (command line)
def _is_option_token(token: str) -> bool:
    """A command-line token that names an option (-name), not a (negative) number."""
    if not token.startswith("-"):
        return False
    try:
        float(token)
    except ValueError:
        return True
    return False


def parse_petsc_args(tokens) -> dict[str, str]:
    """PETSc options as on a PETSc command line, ``-name [value] ...``, as {name: value}
    (names without the '-'; an option without a value gets "": a flag, or a viewer
    printing to the terminal). CaseError for a token that is neither."""
    options, i = {}, 0
    while i < len(tokens):
        token = tokens[i]
        if not (_is_option_token(token) and re.fullmatch(r"-[A-Za-z][A-Za-z0-9_]*", token)):
            raise CaseError([("", f"expected a PETSc option -name, got {_short(token)}")],
                            source="--petsc", what="PETSc options")
        has_value = i + 1 < len(tokens) and not _is_option_token(tokens[i + 1])
        options[token[1:]] = tokens[i + 1] if has_value else ""
        i += 2 if has_value else 1
    return options


def with_petsc_options(case: Case, options: Mapping) -> Case:
    """``case`` with ``options`` (names without '-') merged over its ``[solver]
    petsc_options`` (the given ones win), checked as those of a case file are; CaseError
    naming the option (``-name``) otherwise. The case is frozen: this is a new one."""
    merged = {**case.solver.petsc_options, **options}
    try:
        solver = Solver.model_validate({"petsc_options": merged, "prefix": case.solver.prefix})
    except ValidationError as exc:
        issues = [(p.replace("petsc_options.", "-", 1), m) for p, m in _convert(exc)]
        raise CaseError(issues, source="--petsc", what="PETSc options") from None
    return case.model_copy(update={"solver": solver})
