"""gmsh generators for the 2D dolfrac domains (lengths in metres).

Each generator adds a new model to the *current* gmsh session (the caller calls
``gmsh.initialize``), builds the geometry, size fields and physical groups, meshes it
with linear triangles and returns an info dict with ``bounds`` (xmin, ymin, xmax, ymax),
``holes`` (list of ``(center, radius)`` of meshed holes) and ``num_triangles``.

Physical groups: surface ``"domain"`` = 1; curves ``"left"`` = 1, ``"right"`` = 2,
``"bottom"`` = 3, ``"top"`` = 4, ``"wellbore"`` = 5 (hole wall); the walls of the holes
of ``plate_with_holes`` are 6, 7, ... (``HOLE_ID0 + i``), named ``"hole<i>"`` or by
their ``name``.

Refinement specs (``refine`` lists) are dicts of either form
``{"segment": [[x0, y0], [x1, y1]], "h": h_fine, "width": w}`` (size ``h_fine`` on the
segment, growing linearly back to ``h`` over distance ``w``),
``{"disk": [[cx, cy], r], "h": h_fine, "width": w}`` (same, inside a disk),
``{"ring": [[cx, cy], r], "h": h_fine, "width": w}`` (same, along a circle) or
``{"box": [xmin, ymin, xmax, ymax], "h": h_fine, "width": w}`` (``width`` optional:
transition thickness outside the box, default the coarse size ``h``). None needs
embedded geometry.
"""

import math
from numbers import Real

import gmsh

DOMAIN = 1
BOUNDARY_IDS = {"left": 1, "right": 2, "bottom": 3, "top": 4, "wellbore": 5}
HOLE_ID0 = 6  # wall of hole i of plate_with_holes: HOLE_ID0 + i
HOLE_KEYS = ("center", "radius", "h", "width", "name")  # of each hole of plate_with_holes


def _positive(name, value):
    """Return value as a float; ValueError naming the parameter unless finite and > 0."""
    if isinstance(value, bool) or not isinstance(value, Real) or not (
            math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def _box_bounds(name, box):
    """Return box as 4 floats; ValueError naming the parameter unless xmin<xmax, ymin<ymax."""
    xmin, ymin, xmax, ymax = (float(v) for v in box)
    if not (xmin < xmax and ymin < ymax):
        raise ValueError(f"{name} must be (xmin, ymin, xmax, ymax) with xmin < xmax and "
                         f"ymin < ymax, got {box!r}")
    return xmin, ymin, xmax, ymax


def _new_model(name):
    gmsh.model.add(name)
    for option in ("MeshSizeFromPoints", "MeshSizeFromCurvature", "MeshSizeExtendFromBoundary"):
        gmsh.option.setNumber(f"Mesh.{option}", 0)
    gmsh.option.setNumber("Mesh.ElementOrder", 1)
    gmsh.option.setNumber("Mesh.Algorithm", 6)  # Frontal-Delaunay, triangles only


def _rectangle(width, height, center):
    """Add the rectangle's 4 lines; return (curve loop tag, {side name: line tag})."""
    cx, cy = center
    x0, x1 = cx - width / 2, cx + width / 2
    y0, y1 = cy - height / 2, cy + height / 2
    p = [gmsh.model.geo.addPoint(x, y, 0) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]
    sides = {
        "bottom": gmsh.model.geo.addLine(p[0], p[1]),
        "right": gmsh.model.geo.addLine(p[1], p[2]),
        "top": gmsh.model.geo.addLine(p[2], p[3]),
        "left": gmsh.model.geo.addLine(p[3], p[0]),
    }
    loop = gmsh.model.geo.addCurveLoop([sides[s] for s in ("bottom", "right", "top", "left")])
    return loop, sides


def _circle(center, radius):
    """Add a circle as 4 arcs; return (curve loop tag, arc tags)."""
    cx, cy = center
    c = gmsh.model.geo.addPoint(cx, cy, 0)
    p = [gmsh.model.geo.addPoint(cx + radius * math.cos(a * math.pi / 2),
                                 cy + radius * math.sin(a * math.pi / 2), 0) for a in range(4)]
    arcs = [gmsh.model.geo.addCircleArc(p[i], c, p[(i + 1) % 4]) for i in range(4)]
    return gmsh.model.geo.addCurveLoop(arcs), arcs


def _segment_distance(p0, p1):
    """MathEval expression of the distance from (x, y) to segment p0-p1."""
    (x0, y0), (x1, y1) = p0, p1
    dx, dy = x1 - x0, y1 - y0
    length2 = dx * dx + dy * dy
    if length2 == 0:
        return f"sqrt((x-({x0}))^2+(y-({y0}))^2)"
    t = f"min(1,max(0,((x-({x0}))*({dx})+(y-({y0}))*({dy}))/({length2})))"
    return f"sqrt((x-({x0})-{t}*({dx}))^2+(y-({y0})-{t}*({dy}))^2)"


def _disk_distance(center, radius):
    """MathEval expression of the distance from (x, y) to a disk (0 inside)."""
    cx, cy = center
    return f"max(0,sqrt((x-({cx}))^2+(y-({cy}))^2)-({radius}))"


def _ring_distance(center, radius):
    """MathEval expression of the distance from (x, y) to a circle."""
    cx, cy = center
    return f"abs(sqrt((x-({cx}))^2+(y-({cy}))^2)-({radius}))"


def _threshold(distance_expr, h_fine, h, width):
    """Field: size h_fine where distance is 0, growing linearly to h at distance width."""
    field = gmsh.model.mesh.field
    dist = field.add("MathEval")
    field.setString(dist, "F", distance_expr)
    f = field.add("Threshold")
    field.setNumber(f, "InField", dist)
    field.setNumber(f, "SizeMin", h_fine)
    field.setNumber(f, "SizeMax", h)
    field.setNumber(f, "DistMin", 0.0)
    field.setNumber(f, "DistMax", width)
    return f


def _box(bounds, h_fine, h, width):
    """Field: size h_fine inside the box, h outside (linear transition over width)."""
    field = gmsh.model.mesh.field
    f = field.add("Box")
    for key, value in zip(("XMin", "YMin", "XMax", "YMax"), bounds):
        field.setNumber(f, key, value)
    field.setNumber(f, "VIn", h_fine)
    field.setNumber(f, "VOut", h)
    field.setNumber(f, "Thickness", width)
    return f


def _refine_field(spec, h):
    """Build the size field of one refinement spec (see module docstring)."""
    kinds = [k for k in ("segment", "disk", "ring", "box") if isinstance(spec, dict) and k in spec]
    if len(kinds) != 1:
        raise ValueError(f"refine: each spec needs exactly one of 'segment', 'disk', 'ring' or 'box', "
                         f"got {spec!r}")
    h_fine = _positive("refine h", spec.get("h"))
    if kinds[0] == "segment":
        (x0, y0), (x1, y1) = ((float(x), float(y)) for x, y in spec["segment"])
        width = _positive("refine width", spec.get("width"))
        return _threshold(_segment_distance((x0, y0), (x1, y1)), h_fine, h, width)
    if kinds[0] in ("disk", "ring"):
        (cx, cy), radius = spec[kinds[0]]
        cx, cy = float(cx), float(cy)
        width = _positive("refine width", spec.get("width"))
        dist = _disk_distance if kinds[0] == "disk" else _ring_distance
        return _threshold(dist((cx, cy), _positive(f"refine {kinds[0]} radius", radius)), h_fine, h, width)
    bounds = _box_bounds("refine box", spec["box"])
    return _box(bounds, h_fine, h, _positive("refine width", spec.get("width", h)))


def _set_size(h, fields):
    """Background size: min of the constant h and all refinement fields."""
    field = gmsh.model.mesh.field
    const = field.add("MathEval")
    field.setString(const, "F", repr(h))
    background = field.add("Min")
    field.setNumbers(background, "FieldsList", [const, *fields])
    field.setAsBackgroundMesh(background)


def _finish(surface, curves, bounds, holes, ids=None):
    """Tag physical groups (curve ids ``ids``, default ``BOUNDARY_IDS``), mesh in 2D and
    return the info dict."""
    gmsh.model.geo.synchronize()
    gmsh.model.addPhysicalGroup(2, [surface], DOMAIN, name="domain")
    for name, tags in curves.items():
        gmsh.model.addPhysicalGroup(1, tags, (ids or BOUNDARY_IDS)[name], name=name)
    gmsh.model.mesh.generate(2)
    _, elements, _ = gmsh.model.mesh.getElements(2)
    return {"bounds": bounds, "holes": holes, "num_triangles": int(sum(map(len, elements)))}


def _rect_bounds(width, height, center):
    cx, cy = (float(c) for c in center)
    return (cx - width / 2, cy - height / 2, cx + width / 2, cy + height / 2)


def plate(width, height, h, center=(0.0, 0.0), refine=None):
    """Rectangle ``width`` x ``height`` (m) centred at ``center``, element size ``h`` (m)."""
    width, height, h = _positive("width", width), _positive("height", height), _positive("h", h)
    _new_model("plate")
    loop, sides = _rectangle(width, height, center)
    surface = gmsh.model.geo.addPlaneSurface([loop])
    _set_size(h, [_refine_field(s, h) for s in refine or []])
    curves = {name: [tag] for name, tag in sides.items()}
    return _finish(surface, curves, _rect_bounds(width, height, center), [])


def plate_with_hole(width, height, h, hole_center=(0.0, 0.0), hole_radius=0.1, h_hole=None,
                    refine=None):
    """Rectangle (m) centred at (0, 0) with a meshed circular hole (the wellbore).

    ``h_hole`` (m) is the size on the hole wall (default: 1/32 of its circumference,
    capped at ``h``); it grows linearly back to ``h`` over ``10 * hole_radius``.
    """
    width, height, h = _positive("width", width), _positive("height", height), _positive("h", h)
    radius = _positive("hole_radius", hole_radius)
    h_hole = min(h, 2 * math.pi * radius / 32) if h_hole is None else _positive("h_hole", h_hole)
    bounds = _rect_bounds(width, height, (0.0, 0.0))
    cx, cy = (float(c) for c in hole_center)
    if not (bounds[0] < cx - radius and cx + radius < bounds[2]
            and bounds[1] < cy - radius and cy + radius < bounds[3]):
        raise ValueError(f"hole_center/hole_radius: hole ({cx}, {cy}), r={radius} is not "
                         f"strictly inside the domain {bounds}")
    _new_model("plate_with_hole")
    outer, sides = _rectangle(width, height, (0.0, 0.0))
    hole, arcs = _circle((cx, cy), radius)
    surface = gmsh.model.geo.addPlaneSurface([outer, hole])
    fields = [_threshold(_disk_distance((cx, cy), radius), h_hole, h, 10 * radius)]
    _set_size(h, fields + [_refine_field(s, h) for s in refine or []])
    curves = {name: [tag] for name, tag in sides.items()} | {"wellbore": arcs}
    return _finish(surface, curves, bounds, [((cx, cy), radius)])


def hole_specs(holes, bounds, h):
    """The holes of ``plate_with_holes`` as ``(name, (cx, cy), radius, h_wall, width)``;
    ValueError naming ``holes[i]`` unless each is a table of ``HOLE_KEYS`` with a centre
    and a radius, strictly inside ``bounds`` and apart from the others, and the names are
    distinct and not those of the outer sides. Defaults: ``name`` ``"hole<i>"``, ``h``
    (the wall size) min(h, 2πr/32), ``width`` (the transition back to h) 10 r."""
    if isinstance(holes, dict) or not isinstance(holes, (list, tuple)) or not holes:
        raise ValueError(f"holes must be a non-empty list of {{center, radius, ...}} tables, got {holes!r}")
    out = []
    for i, spec in enumerate(holes):
        if not isinstance(spec, dict) or set(spec) - set(HOLE_KEYS) or not {"center", "radius"} <= set(spec):
            raise ValueError(f"holes[{i}]: a table with center and radius (and optionally h, width, name) "
                             f"is needed, got {spec!r}")
        cx, cy = (float(c) for c in spec["center"])
        r = _positive(f"holes[{i}] radius", spec["radius"])
        h_wall = min(h, 2 * math.pi * r / 32) if spec.get("h") is None else _positive(f"holes[{i}] h", spec["h"])
        width = 10 * r if spec.get("width") is None else _positive(f"holes[{i}] width", spec["width"])
        name = str(spec.get("name", f"hole{i}"))
        if name in BOUNDARY_IDS or name in [o[0] for o in out]:
            raise ValueError(f"holes[{i}] name: {name!r} already names a boundary")
        if not (bounds[0] < cx - r and cx + r < bounds[2] and bounds[1] < cy - r and cy + r < bounds[3]):
            raise ValueError(f"holes[{i}]: hole ({cx}, {cy}), r={r} is not strictly inside the domain {bounds}")
        for j, (_, (ox, oy), ro, _, _) in enumerate(out):
            if math.hypot(cx - ox, cy - oy) <= r + ro:
                raise ValueError(f"holes[{i}]: overlaps or touches holes[{j}]")
        out.append((name, (cx, cy), r, h_wall, width))
    return out


def plate_with_holes(width, height, h, holes, center=(0.0, 0.0), refine=None):
    """Rectangle ``width`` x ``height`` (m) centred at ``center`` with several meshed
    circular holes: ``holes`` = [{"center": [x, y], "radius": r, "h": wall size,
    "width": transition, "name": boundary name}, ...] (see ``hole_specs``; sizes in m).
    The wall of hole i is the boundary ``name`` (default ``"hole<i>"``), id
    ``HOLE_ID0 + i``; the size is ``h`` on the wall, growing linearly back to the
    plate's ``h`` over ``width``."""
    width, height, h = _positive("width", width), _positive("height", height), _positive("h", h)
    bounds = _rect_bounds(width, height, center)
    specs = hole_specs(holes, bounds, h)
    _new_model("plate_with_holes")
    outer, sides = _rectangle(width, height, tuple(float(c) for c in center))
    loops, curves, fields = [outer], {name: [tag] for name, tag in sides.items()}, []
    for name, c, r, h_wall, band in specs:
        loop, arcs = _circle(c, r)
        loops.append(loop)
        curves[name] = arcs
        fields.append(_threshold(_disk_distance(c, r), h_wall, h, band))
    surface = gmsh.model.geo.addPlaneSurface(loops)
    _set_size(h, fields + [_refine_field(s, h) for s in refine or []])
    ids = BOUNDARY_IDS | {name: HOLE_ID0 + i for i, (name, *_) in enumerate(specs)}
    return _finish(surface, curves, bounds, [(c, r) for _, c, r, _, _ in specs], ids) \
        | {"hole_names": [name for name, *_ in specs]}


def panel(h=0.078, h_crack=None, crack_band=0.3):
    """Section 3 tension panel: 3 m x 3 m square, corners (0, 0)-(3, 3).

    Uniform size ``h`` (m) by default (~3,400 triangles). If ``h_crack`` (m) is given,
    the expected crack path (0, 1.5)-(2.2, 1.6) is refined to ``h_crack``, growing back
    to ``h`` over ``crack_band`` (m).
    """
    refine = None
    if h_crack is not None:
        h_crack, crack_band = _positive("h_crack", h_crack), _positive("crack_band", crack_band)
        refine = [{"segment": [[0.0, 1.5], [2.2, 1.6]], "h": h_crack, "width": crack_band}]
    info = plate(3.0, 3.0, h, center=(1.5, 1.5), refine=refine)
    return info | {"crack_path": ((0.0, 1.5), (2.2, 1.6))}


def base_case(h=0.2, h_hole=0.02, h_path=0.04, path_band=0.5, h_cavity=0.05,
              cavity_band=0.5):
    """Section 4.1 base case: 10 m x 5 m centred on a meshed wellbore (r = 0.1 m) at (0, 0).

    Sizes (m): ``h`` far field, ``h_hole`` on the wellbore wall, ``h_path`` along the
    x-axis path from the wellbore to x = 4 m and ``h_cavity`` inside the (unmeshed)
    cavity of radius 0.5 m centred at (1.25, -0.25); the sizes grow back to ``h`` over
    ``path_band`` and ``cavity_band``. Defaults give ~5,600 triangles.
    """
    radius, cavity = 0.1, ((1.25, -0.25), 0.5)
    h_path, path_band = _positive("h_path", h_path), _positive("path_band", path_band)
    h_cavity, cavity_band = _positive("h_cavity", h_cavity), _positive("cavity_band", cavity_band)
    refine = [{"segment": [[-2.5, 0.0], [4.0, 0.0]], "h": h_path, "width": path_band},
              {"disk": [list(cavity[0]), cavity[1]], "h": h_cavity, "width": cavity_band}]
    info = plate_with_hole(10.0, 5.0, h, hole_radius=radius, h_hole=h_hole, refine=refine)
    return info | {"cavity": cavity}


def two_stage(h=2.5, h_zone=0.8, zone=(-15.0, -25.0, 15.0, 25.0), zone_band=10.0):
    """Section 4.2 two-stage case: 100 m x 100 m centred at (0, 0).

    The horizontal wellbore (x axis) is not meshed; the stages are at x = -5 and +5 m,
    each with an initial 2.5 m fracture along y through y = 0. Size ``h_zone`` (m) in the
    box ``zone`` (xmin, ymin, xmax, ymax) growing to ``h`` over ``zone_band``.
    Defaults give ~10,300 triangles.
    """
    h_zone, zone_band = _positive("h_zone", h_zone), _positive("zone_band", zone_band)
    refine = [{"box": list(_box_bounds("zone", zone)), "h": h_zone, "width": zone_band}]
    info = plate(100.0, 100.0, h, refine=refine)
    stages = [((x, -1.25), (x, 1.25)) for x in (-5.0, 5.0)]
    return info | {"wellbore_line": ((-50.0, 0.0), (50.0, 0.0)), "initial_fractures": stages}


def frictional_plate(h=0.65, refine=None):
    """Frictional-crack case: 20 m x 20 m square centred at (0, 0), ~2,200 triangles."""
    return plate(20.0, 20.0, h, refine=refine)
