"""Path metrics (``dolfrac.metrics``) on polylines with known answers."""

import numpy as np
import pytest

from dolfrac import metrics
from dolfrac.xfem.geometry import Cavity


def test_a_wing_kinked_once_then_parallel():
    """A wing that steps up by 0.01 m over its second segment: its deflection, length,
    tortuosity and largest kink (both turns are atan 0.01, the second back)."""
    path = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.01], [3.0, 0.01]])
    m = metrics.wing_metrics(path, np.zeros(2), np.array([1.0, 0.0]), [])
    L = 2.0 + np.hypot(1.0, 0.01)
    assert m["max_deflection"] == pytest.approx(0.01)
    assert m["length"] == pytest.approx(L)
    assert m["tortuosity"] == pytest.approx(L / np.hypot(3.0, 0.01))
    assert m["max_kink_deg"] == pytest.approx(np.degrees(np.arctan(0.01)), rel=1e-12)


def test_the_first_segment_is_measured_against_the_initial_direction():
    path = np.array([[0.0, 0.0], [np.cos(0.3), np.sin(0.3)]])
    m = metrics.wing_metrics(path, np.zeros(2), np.array([1.0, 0.0]), [])
    assert m["max_kink_deg"] == pytest.approx(np.degrees(0.3), rel=1e-12)
    assert metrics.wing_metrics(path[:1], np.zeros(2), np.array([1.0, 0.0]), [])["max_kink_deg"] == 0.0


def test_a_wing_that_passes_above_a_cavity():
    path = np.array([[0.0, 0.0], [2.0, 0.5], [4.0, 0.5]])
    m = metrics.wing_metrics(path, np.zeros(2), np.array([1.0, 0.0]), [Cavity.circle((2.0, 0.0), 0.2)])
    (c,) = m["cavities"]
    # the first segment passes nearest, 1/√4.25 m from the centre (sampled 20 times a segment)
    assert c["side"] == "above" and c["closest"] == pytest.approx(1 / np.sqrt(4.25) - 0.2, rel=2e-3)
