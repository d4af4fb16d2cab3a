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
Only the standard library and pydantic are imported here (no gmsh, no DOLFINx).
"""

import difflib
import math
import re
import tomllib
from collections.abc import Mapping
from decimal import Decimal
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, get_args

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
    "InSitu",
    "Material",
    "Mesh",
    "Output",
    "Propagation",
    "Solver",
    "Traction",
    "load_case",
    "parse_case",
]

GeneratorName = Literal["plate", "plate_with_hole", "panel", "base_case", "two_stage",
                        "frictional_plate"]
BoundaryName = Literal["left", "right", "bottom", "top", "wellbore"]
GENERATORS: tuple[str, ...] = get_args(GeneratorName)
BOUNDARIES: tuple[str, ...] = get_args(BoundaryName)

# Keyword parameters of the generators in meshes/generators.py (kept in sync by a test).
# "required" have no default in the generator; everything else is optional.
GENERATOR_PARAMS: dict[str, dict[str, tuple[str, ...]]] = {
    "plate": {"required": ("width", "height", "h"), "optional": ("center", "refine")},
    "plate_with_hole": {"required": ("width", "height", "h"),
                        "optional": ("hole_center", "hole_radius", "h_hole", "refine")},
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
    """An invalid case file or dict.

    ``issues`` is a list of ``(dotted_path, message)``; ``str(err)`` has one
    ``path: message`` line per issue, after a header naming the ``source``.
    """

    def __init__(self, issues, source="<dict>"):
        if isinstance(issues, str):
            issues = [("", issues)]
        self.issues = list(issues)
        self.source = str(source)
        lines = [f"{p}: {m}" if p else m for p, m in self.issues]
        super().__init__(f"invalid case {self.source}:\n" + "\n".join("  " + s for s in lines))


class _Issues(ValueError):
    """Raised inside validators: ``items`` are (relative loc tuple, message)."""

    def __init__(self, items):
        self.items = list(items)
        super().__init__("; ".join(m for _, m in self.items))


def _fmt(x) -> str:
    """Short, exact-looking number: -3e9, 0.5, 12, 1.5e-05."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return repr(x)
    if isinstance(x, int):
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


def _show(v) -> str:
    """A value as the user wrote it, for 'got ...' parts of messages."""
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_show(c) for c in v) + "]"
    if isinstance(v, Mapping):
        return "a table"
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return _fmt(v)
    if isinstance(v, bool):
        return "true" if v else "false"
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
    msg = f"unknown key {key!r}"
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


def _pair_validator(what: str):
    def check(v):
        if isinstance(v, (list, tuple)) and len(v) == 2 and all(_is_number(c) for c in v):
            if not all(math.isfinite(c) for c in v):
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
                         f"(it names the output folder results/<name>; got {name!r})")
    return name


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
    if not (_is_number(h) and h > 0):
        issues.append((loc + ("h",), f"must be a number > 0 (m) (got {_show(h)})"
                       if "h" in spec else "required (the fine element size, m)"))
    if "width" in spec and not (_is_number(spec["width"]) and spec["width"] > 0):
        issues.append((loc + ("width",), f"must be > 0 (got {_show(spec['width'])})"))
    elif "width" not in spec and shapes and shapes[0] in ("segment", "disk", "ring"):
        issues.append((loc + ("width",), "required for a 'segment', 'disk' or 'ring' refinement "
                                         "(transition distance, m)"))
    if len(shapes) == 1:
        shape, value = shapes[0], spec[shapes[0]]
        if shape == "segment":
            ok = (isinstance(value, list) and len(value) == 2
                  and all(isinstance(p, list) and len(p) == 2 and all(map(_is_number, p))
                          for p in value))
            what = "[[x0, y0], [x1, y1]]"
        elif shape in ("disk", "ring"):
            ok = (isinstance(value, list) and len(value) == 2 and isinstance(value[0], list)
                  and len(value[0]) == 2 and all(map(_is_number, value[0]))
                  and _is_number(value[1]) and value[1] > 0)
            what = "[[cx, cy], radius > 0]"
        else:
            ok = (isinstance(value, list) and len(value) == 4 and all(map(_is_number, value))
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
    """``[mesh]``: a generator of meshes/generators.py and its keyword ``params`` (m)."""

    generator: GeneratorName
    params: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _check_params(self):
        spec, p, issues = GENERATOR_PARAMS[self.generator], self.params, []
        allowed = spec["required"] + spec["optional"]
        for key, value in p.items():
            loc = ("params", key)
            if key not in allowed:
                msg = _unknown_key(key, list(allowed)).replace(
                    f"unknown key {key!r}", f"unknown parameter {key!r} for generator "
                                            f"{self.generator!r}", 1)
                issues.append((loc, msg))
            elif not _is_toml_value(value):
                issues.append((loc, f"must be a number, string, array or table (got {value!r})"))
            elif key in _POSITIVE_PARAMS:
                if not _is_number(value):
                    issues.append((loc, f"must be a number (got {_show(value)})"))
                elif not (math.isfinite(value) and value > 0):
                    issues.append((loc, f"must be > 0 (got {_show(value)})"))
            elif key in _POINT_PARAMS:
                if not (isinstance(value, list) and len(value) == 2
                        and all(_is_number(c) and math.isfinite(c) for c in value)):
                    issues.append((loc, f"must be a point [x, y] (got {_show(value)})"))
            elif key in _BOX_PARAMS:
                if not (isinstance(value, list) and len(value) == 4 and all(map(_is_number, value))
                        and value[0] < value[2] and value[1] < value[3]):
                    issues.append((loc, f"must be [xmin, ymin, xmax, ymax] with xmin < xmax and "
                                        f"ymin < ymax (got {_show(value)})"))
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
        if not issues and self.hole() is not None:
            (cx, cy), r = self.hole()
            x0, y0, x1, y1 = self.bounds()
            if not (x0 < cx - r and cx + r < x1 and y0 < cy - r and cy + r < y1):
                issues.append((("params", "hole_center"),
                               f"the hole (centre {_pt((cx, cy))}, radius {_fmt(r)}) is not "
                               f"strictly inside the domain {_dom(self.bounds())}"))
        if issues:
            raise _Issues(issues)
        return self

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the rectangle the generator meshes (m)."""
        if self.generator in _FIXED_BOUNDS:
            return _FIXED_BOUNDS[self.generator]
        w, h = float(self.params["width"]), float(self.params["height"])
        # plate_with_hole is always centred at (0, 0); plate at `center`.
        cx, cy = (self.params.get("center", (0.0, 0.0)) if self.generator == "plate"
                  else (0.0, 0.0))
        cx, cy = float(cx), float(cy)
        return (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)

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
    """``[material]``: linear elastic rock and its fracture toughness."""

    UNIT_KEYS = {"E_GPa": ("E", "1e9", "GPa", "Pa"),
                 "K_IC_MPa_sqrtm": ("K_IC", "1e6", "MPa·m^½", "Pa·m^½")}
    E: Positive
    nu: Annotated[Num, Field(ge=0, lt=0.5)]
    K_IC: NonNegative = 1e6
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
    """``[[traction]]``: a constant traction vector [tx, ty] (Pa) on a named boundary."""

    UNIT_KEYS = {"value_MPa": ("value", "1e6", "MPa", "Pa")}
    boundary: BoundaryName
    value: Vector


class BC(_Section):
    """``[[bc]]``: displacement constraint on a boundary, or at one point."""

    boundary: BoundaryName | None = None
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
    points: Annotated[tuple[Point, ...], Field(min_length=2)]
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
    """``[fluid]``: Newtonian fluid, injection rate per unit thickness, Carter leak-off."""

    mu: Positive
    Q_inj: Positive
    C_L: NonNegative = 0.0
    injection_point: Point | None = None


class Propagation(_Section):
    """``[propagation]``: fixed tip increment per step and the step control.

    ``tip_asymptote`` (fluid-driven runs): the propagation condition, ``"lefm"``
    (K_e = K_IC, the paper's) or ``"universal"`` (the aperture at ``tip_distance``
    tip-element sizes behind the tip matches the universal HF tip asymptote at the
    tip speed; see ``dolfrac.asymptote``); ``"auto"``: universal unless the
    dimensionless toughness K_m ≥ 4 (toughness-dominated). ``start``: from the
    closed initial HF at t = 0, or ``"moving"``, from the initial HF already
    propagating as the M-vertex KGD of its length (``hydraulic.moving_start``).
    ``stop_past_cavities``: end the run once every active tip lies beyond every
    cavity along its direction of growth (``propagation.past_cavities``)."""

    increment: Positive
    max_steps: Annotated[StrictInt, Field(ge=1)] = 40
    control: Literal["toughness", "mass-balance"] = "toughness"
    tip_asymptote: Literal["auto", "lefm", "universal"] = "auto"
    tip_distance: Annotated[Num, Field(gt=0)] = 2.0
    start: Literal["closed", "moving"] = "closed"
    stop_past_cavities: StrictBool = False
    dt_tol: Annotated[Num, Field(gt=0, lt=1)] = 0.003


_PREFIX_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
_OPTION_RE = re.compile(r"[A-Za-z0-9_]+")


class Solver(_Section):
    """``[solver]``: PETSc options (set under ``prefix``) for dolfrac's solvers."""

    petsc_options: dict[str, Any] = Field(default_factory=dict)
    prefix: StrictStr = "dolfrac_"

    @model_validator(mode="after")
    def _check(self):
        issues = []
        if not _PREFIX_RE.fullmatch(self.prefix):
            issues.append((("prefix",), f"must be letters, digits and '_', starting with a "
                                        f"letter (got {self.prefix!r})"))
        for key, value in self.petsc_options.items():
            loc = ("petsc_options", key)
            if key.startswith("-"):
                issues.append((loc, f"write the option without the leading '-' "
                                    f"({key.lstrip('-')!r})"))
            elif not _OPTION_RE.fullmatch(key):
                issues.append((loc, "must be a PETSc option name (letters, digits, '_'); "
                                    "write dotted names flat, e.g. snes_rtol"))
            if not isinstance(value, (str, bool, int, float)):
                issues.append((loc, f"must be a string, number or boolean (got {_show(value)})"))
            elif isinstance(value, float) and not math.isfinite(value):
                issues.append((loc, f"must be finite (got {value!r})"))
        if issues:
            raise _Issues(issues)
        return self


class Output(_Section):
    """``[output]``: which files to write besides summary.json."""

    xdmf: StrictBool = True
    figure: StrictBool = True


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
    return (x / a) ** 2 + (y / b) ** 2 <= 1.0 + 1e-12


def _on_ellipse(cav: Cavity, p) -> bool:
    """p on the ellipse boundary (within round-off): a point there is in the solid."""
    (cx, cy), (a, b) = cav.center, cav.axes
    t = math.radians(cav.angle_deg)
    dx, dy = p[0] - cx, p[1] - cy
    x = math.cos(t) * dx + math.sin(t) * dy
    y = -math.sin(t) * dx + math.cos(t) * dy
    return abs((x / a) ** 2 + (y / b) ** 2 - 1.0) <= 1e-12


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


# ------------------------------------------------------------------------------ case
class Case(_Section):
    """A whole case file. Tables map to fields of the same name ([[crack]] -> ``crack``)."""

    case: CaseInfo
    mesh: Mesh
    material: Material
    insitu: InSitu = Field(default_factory=InSitu)
    traction: tuple[Traction, ...] = ()
    bc: tuple[BC, ...] = ()
    crack: tuple[Crack, ...] = ()
    cavity: tuple[Cavity, ...] = ()
    fluid: Fluid | None = None
    propagation: Propagation | None = None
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

    def injection_point(self) -> tuple[float, float]:
        """``fluid.injection_point`` if given, else the wellbore centre, else (0, 0)."""
        if self.fluid is not None and self.fluid.injection_point is not None:
            return self.fluid.injection_point
        hole = self.wellbore()
        return hole[0] if hole is not None else (0.0, 0.0)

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
        if kind in ("propagation", "hydraulic") and not self.crack:
            issues.append((("crack",), f"kind = {kind!r} needs at least one [[crack]]"))
        elif kind == "hydraulic" and not any(c.kind == "HF" for c in self.crack):
            issues.append((("crack",), "kind = 'hydraulic' needs at least one crack "
                                       "with kind = 'HF'"))
        bounds, hole = self.domain_bounds(), self.wellbore()
        dom = _dom(bounds)
        x0, y0, x1, y1 = bounds
        width, height = x1 - x0, y1 - y0
        tol = 1e-12 * max(width, height)

        def strictly_inside(p):
            return x0 + tol < p[0] < x1 - tol and y0 + tol < p[1] < y1 - tol

        def in_closed(p):
            return x0 - tol <= p[0] <= x1 + tol and y0 - tol <= p[1] <= y1 + tol

        def in_hole(p):
            return hole is not None and math.dist(p, hole[0]) < hole[1] - tol

        hole_txt = (f"the wellbore hole (centre {_pt(hole[0])}, radius {_fmt(hole[1])})"
                    if hole else "")
        # Named boundaries.
        for name, items in (("traction", self.traction), ("bc", self.bc)):
            for i, item in enumerate(items):
                if item.boundary == "wellbore" and hole is None:
                    issues.append(((name, i, "boundary"),
                                   f"generator {self.mesh.generator!r} has no wellbore hole"))
        first: dict[str, int] = {}
        for i, t in enumerate(self.traction):
            if t.boundary in first:
                issues.append((("traction", i, "boundary"),
                               f"{t.boundary!r} already has a traction (traction[{first[t.boundary]}])"))
            first.setdefault(t.boundary, i)
        for i, bc in enumerate(self.bc):
            if bc.point is not None:
                if not in_closed(bc.point):
                    issues.append((("bc", i, "point"), f"point {_pt(bc.point)} lies outside the "
                                                       f"domain {dom}"))
                elif in_hole(bc.point) or any(_inside_ellipse(c, bc.point) and not
                                              _on_ellipse(c, bc.point) for c in self.cavity):
                    issues.append((("bc", i, "point"), f"point {_pt(bc.point)} lies inside a "
                                                       f"hole or cavity"))
        # Cracks: interior points strictly inside; edge-crack ends within half the domain size.
        for k, crack in enumerate(self.crack):
            n = len(crack.points)
            for j, p in enumerate(crack.points):
                loc = ("crack", k, "points", j)
                end = j in (0, n - 1)
                if end:
                    if not (x0 - 0.5 * width - tol <= p[0] <= x1 + 0.5 * width + tol
                            and y0 - 0.5 * height - tol <= p[1] <= y1 + 0.5 * height + tol):
                        issues.append((loc, f"end point {_pt(p)} lies too far outside the domain "
                                            f"{dom} (an edge-crack end may lie on or outside the "
                                            f"boundary by at most half the domain size)"))
                elif not strictly_inside(p):
                    where = "on the boundary of" if in_closed(p) else "outside"
                    issues.append((loc, f"point {_pt(p)} lies {where} the domain {dom} "
                                        f"(only an end point of an edge crack may)"))
                elif in_hole(p):
                    issues.append((loc, f"point {_pt(p)} lies inside {hole_txt}; only an end "
                                        f"point may (a crack starts at the wellbore wall)"))
            for j in range(n - 1):
                if not _segment_enters(crack.points[j], crack.points[j + 1], bounds, tol):
                    issues.append((("crack", k, "points"),
                                   f"segment {j} ({_pt(crack.points[j])} to "
                                   f"{_pt(crack.points[j + 1])}) lies outside the domain {dom}"))
        # Cavities: inside the domain, away from the wellbore and from each other.
        for i, cav in enumerate(self.cavity):
            (cx, cy), (ex, ey) = cav.center, _half_extents(cav)
            if not (x0 < cx - ex and cx + ex < x1 and y0 < cy - ey and cy + ey < y1):
                issues.append((("cavity", i),
                               f"is not fully inside the domain {dom}: it spans "
                               f"[{_fmt(cx - ex)}, {_fmt(cx + ex)}] x [{_fmt(cy - ey)}, "
                               f"{_fmt(cy + ey)}]"))
            if hole is not None and _overlaps_circle(cav, *hole):
                if cav.radius is not None:
                    detail = (f": centre distance {_fmt(math.dist(cav.center, hole[0]))} m must "
                              f"exceed cavity radius {_fmt(cav.radius)} m + wellbore radius "
                              f"{_fmt(hole[1])} m")
                else:
                    detail = f" (centre {_pt(hole[0])}, radius {_fmt(hole[1])} m)"
                issues.append((("cavity", i), f"overlaps the wellbore{detail}"))
            for j in range(i):
                if _overlaps(cav, self.cavity[j]):
                    issues.append((("cavity", i), f"overlaps cavity[{j}]"))
        if self.fluid is not None and self.fluid.injection_point is not None:
            if not in_closed(self.fluid.injection_point):
                issues.append((("fluid", "injection_point"),
                               f"point {_pt(self.fluid.injection_point)} lies outside the "
                               f"domain {dom}"))
        if issues:
            raise _Issues(issues)
        return self


# --------------------------------------------------------------------------------- API
def parse_case(data: Mapping, source: str = "<dict>") -> Case:
    """Validate a case given as a dict (the parsed TOML); raise CaseError on any problem."""
    if not isinstance(data, Mapping):
        raise CaseError("a case must be a table (dict)", source=source)
    try:
        return Case.model_validate(dict(data))
    except ValidationError as exc:
        raise CaseError(_convert(exc), source=source) from None


def load_case(path) -> Case:
    """Read and validate a TOML case file; raise CaseError (naming the file) on any problem."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise CaseError("no such file", source=path) from None
    except OSError as exc:
        raise CaseError(f"cannot read the file: {exc.strerror or exc}", source=path) from None
    except UnicodeDecodeError as exc:
        raise CaseError(f"not valid UTF-8 text: {exc}", source=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"not valid TOML: {exc}", source=path) from None
    return parse_case(data, source=str(path))
