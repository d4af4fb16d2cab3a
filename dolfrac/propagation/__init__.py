"""Crack propagation: the criteria (``criteria``: maximum hoop stress, Eqs. (17)–(18),
extended Renshaw–Pollard crossing), the near-tip asymptotes of fluid-driven tips
(``asymptote``), the geometric tip advance (``advance``) and the time control of a
fluid-driven step (``timestep``)."""

from dolfrac.propagation.criteria import (CrossingDecision, critical_load_factor, equivalent_sif,
                                          fluid_driven_sif, kink_angle, renshaw_pollard)

__all__ = ["CrossingDecision", "critical_load_factor", "equivalent_sif", "fluid_driven_sif", "kink_angle",
           "renshaw_pollard"]
