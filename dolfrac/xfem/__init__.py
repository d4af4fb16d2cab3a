"""XFEM on level sets, on mainline DOLFINx (the discretisation; no physics here).

- ``geometry``: cracks (polylines, tips), cavities (circles, ellipses), ``Geometry``;
- ``cut``: level-set-cut quadrature (cell classification, conforming sub-cells);
- ``background``: the background mesh and its vector P1 space;
- ``kinds``: the enrichment registry of Eq. (7) and the mesh tags;
- ``intmesh``: the integration mesh of the cut region and its tags;
- ``space``: ``EnrichedSpace`` (node sets, dof layout, prolongation P, transfer);
- ``fields``: the UFL of Eq. (7) on the cut mesh; ``evaluate``: pointwise values;
- ``fluid``: the fluid nodes and pressure dofs of the hydraulic fractures;
- ``layout``: named block layouts across MPI ranks.
"""

from dolfrac.xfem.background import Background
from dolfrac.xfem.geometry import Cavity, Crack, Geometry, Tip
from dolfrac.xfem.kinds import CUT_PLAIN, CUT_TIP, REGISTRY, STD_REGION, face_tag
from dolfrac.xfem.space import EnrichedSpace

__all__ = ["Background", "Cavity", "Crack", "EnrichedSpace", "Geometry", "Tip", "REGISTRY", "CUT_PLAIN",
           "CUT_TIP", "STD_REGION", "face_tag"]
