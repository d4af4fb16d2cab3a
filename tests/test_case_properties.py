"""Property tests: any mutation of a valid case (wrong types, missing or unknown keys,
NaN/inf, huge or negative numbers, deep nesting, long strings) either validates or raises
CaseError, never anything else; the same for restart states. Bounded: about 10 s."""

import copy
import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dolfrac.case import Case, CaseError, parse_case, validate_state


def propagation_case():
    """A valid propagation case touching most tables."""
    return {
        "case": {"name": "prop", "kind": "propagation", "description": "x"},
        "mesh": {"generator": "plate", "params": {
            "width": 4.0, "height": 4.0, "h": 0.25, "center": [0.0, 0.0],
            "refine": [{"segment": [[-1.0, 0.0], [1.0, 0.0]], "h": 0.1, "width": 0.5},
                       {"box": [-0.5, -0.5, 0.5, 0.5], "h": 0.1}]}},
        "material": {"E_GPa": 30.0, "nu": 0.2, "K_IC": 1e6, "plane": "stress"},
        "insitu": {"sigma_H_MPa": 5.0, "sigma_h": 1e6, "sigma_H_direction": "y"},
        "traction": [{"boundary": "top", "value_MPa": [0.0, 1.0]}],
        "bc": [{"boundary": "bottom", "type": "roller_y"}, {"type": "point_fixed", "point": [0.0, -2.0]}],
        "crack": [{"points": [[-0.5, 0.0], [0.5, 0.0]]},
                  {"points": [[-1.0, 1.0], [1.0, 1.0]], "kind": "NF", "phi_f_deg": 20.0,
                   "kN": 1e12, "kT": 1e12}],
        "cavity": [{"center": [1.0, -1.0], "radius": 0.2},
                   {"center": [-1.0, -1.0], "semi_axes": [0.3, 0.1], "angle_deg": 30.0}],
        "propagation": {"increment": 0.1, "max_steps": 5},
        "solver": {"petsc_options": {"snes_rtol": 1e-9, "ksp_monitor": True}, "prefix": "p_"},
        "output": {"xdmf": False, "figure": True},
    }


assert isinstance(parse_case(propagation_case()), Case)

leaves = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(min_value=-10**400, max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0, -1, 1e308, -1e-308, 2**63]),
    st.text(max_size=20), st.text(min_size=200, max_size=400),
    st.sampled_from(["HF", "NF", "static", "plate", "top", "fixed", "strain", ":x.txt", "binary", ""]),
)
values = st.recursive(
    leaves,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12)


def deep(depth: int):
    v = 1.0
    for k in range(depth):
        v = [v] if k % 2 else {"a": v}
    return v


def paths(data, prefix=()):
    """Every (path, value) of a nested dict/list."""
    yield prefix, data
    if isinstance(data, dict):
        for k, v in data.items():
            yield from paths(v, prefix + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from paths(v, prefix + (i,))


ALL_PATHS = [p for p, _ in paths(propagation_case()) if p]
KEYS = sorted({p[-1] for p in ALL_PATHS if isinstance(p[-1], str)})


@st.composite
def mutated_cases(draw):
    data = copy.deepcopy(propagation_case())
    for _ in range(draw(st.integers(1, 4))):
        path = draw(st.sampled_from(ALL_PATHS))
        parent = data
        try:
            for part in path[:-1]:
                parent = parent[part]
            parent[path[-1]]
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed or replaced this path
        if not isinstance(parent, (dict, list)):
            continue
        action = draw(st.sampled_from(["replace", "delete", "unknown", "deep", "nonfinite", "scale"]))
        key = path[-1]
        if action == "replace":
            parent[key] = draw(values)
        elif action == "delete":
            del parent[key]
        elif action == "unknown" and isinstance(parent, dict):
            parent[draw(st.sampled_from(KEYS) | st.text(max_size=12))] = draw(values)
        elif action == "deep":
            parent[key] = deep(draw(st.integers(20, 200)))
        elif action == "nonfinite":
            parent[key] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        elif isinstance(parent[key], float) or type(parent[key]) is int and abs(parent[key]) < 2**62:
            factor = draw(st.sampled_from([-1, 0, 1e-300, 1e300, None]))
            parent[key] = -(10**400) if factor is None else parent[key] * factor
    return data


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_cases())
def test_mutated_cases_validate_or_raise_case_error(data):
    try:
        case = parse_case(data)
    except CaseError as exc:
        assert exc.issues and all(isinstance(p, str) and isinstance(m, str) for p, m in exc.issues)
        str(exc)
    else:
        assert isinstance(case, Case)


@settings(max_examples=150, deadline=None)
@given(values)
def test_arbitrary_values_validate_or_raise_case_error(data):
    try:
        parse_case(data)
    except CaseError:
        pass


def valid_state():
    return {"step": 2, "kind": "propagation", "strategy": {}, "kinks": [], "kink_corrections": 0,
            "cracks": [{"points": [[-0.6, 0.0], [-0.5, 0.0], [0.5, 0.0], [0.6, 0.0]], "tip_start": True,
                        "tip_end": True, "kind": "HF", "state": ["active", "active"]},
                       {"points": [[-1.0, 1.0], [1.0, 1.0]], "tip_start": True, "tip_end": True,
                        "kind": "NF", "state": ["active", "none"]}],
            "penetrated": [[0, -1, 1]]}


STATE_CASE = parse_case(propagation_case())
validate_state(STATE_CASE, valid_state())
STATE_PATHS = [p for p, _ in paths(valid_state()) if p]


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(STATE_PATHS), values), min_size=1, max_size=3))
def test_mutated_states_validate_or_raise_case_error(edits):
    data = valid_state()
    for path, value in edits:
        parent = data
        try:
            for part in path[:-1]:
                parent = parent[part]
            if isinstance(parent, (dict, list)):
                parent[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            pass  # an earlier edit replaced this path
    try:
        validate_state(STATE_CASE, data)
    except CaseError as exc:
        assert exc.issues and all(isinstance(p, str) for p, _ in exc.issues)
