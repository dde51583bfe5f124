"""The 3D :class:`World3D`: a domain of :class:`~femnav.Solid` with named obstacles and goals."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import manifold3d as m3d

from ..errors import GeometryError
from ._parts import WorldParts
from ._solids import Solid

__all__ = ["World3D"]


@dataclass(frozen=True, eq=False)
class World3D(WorldParts):
    """A 3D domain with named obstacles and goal regions (see :class:`~femnav.World`,
    which builds one when given solids).

    Parameters
    ----------
    domain : Solid
        Its surface is the part ``"wall"``.
    obstacles : dict of str to Solid
        Removed from the domain; overlaps and parts outside the domain are fine.
    goals : dict of str to Solid
        At least one; each inside the domain and not inside an obstacle.

    Raises
    ------
    GeometryError
        Goal outside the domain or inside an obstacle, no free space left,
        malformed or empty parts.
    """

    domain: Solid
    obstacles: Mapping = field(default_factory=dict)
    goals: Mapping = field(default_factory=dict)

    dim = 3

    def __post_init__(self):
        self._init_parts(Solid)
        self.validate()

    @classmethod
    def from_voxels(cls, voxels, resolution: float, origin=(0.0, 0.0, 0.0), *,
                    inflate: float = 0.0, goals: Mapping | None = None) -> "World3D":
        """A world from occupancy voxels: marching cubes to manifold3d solids.

        Parameters
        ----------
        voxels : (nx, ny, nz) bool or float
            Occupied voxels (True, or a probability ≥ ½); ``voxels[i, j, k]`` covers
            ``origin + resolution · ([i, i+1] × [j, j+1] × [k, k+1])``.
        resolution : float
            Voxel size, > 0.
        origin : (x, y, z)
            Corner of voxel (0, 0, 0).
        inflate : float
            Grow every obstacle by this radius (not the grid's box, which is the wall).
        goals : dict of str to (x, y, z, radius) or Solid
            At least one; each centre in a free voxel.

        Returns
        -------
        World3D
            Obstacles named ``"obstacle_<i>_<j>_<k>"`` after their first voxel.
        """
        from ._voxels import voxel_world

        return voxel_world(cls, voxels, resolution, origin, inflate=inflate, goals=goals)

    @property
    def scale(self) -> float:
        """Size of the domain (largest side of its bounding box)."""
        return self.domain.size()

    def _realise(self, shape, h):
        return shape.manifold(h)

    def _union(self, regions):
        return m3d.Manifold.batch_boolean(regions, m3d.OpType.Add) if regions \
            else m3d.Manifold()

    def solids(self, h: float, goal_h: float | None = None
               ) -> tuple[m3d.Manifold, m3d.Manifold, m3d.Manifold, m3d.Manifold]:
        """Old name of :meth:`regions`."""
        return self.regions(h, goal_h)

    def free_space(self, h: float | None = None) -> m3d.Manifold:
        """The free space (domain − obstacles − goals) as a Manifold."""
        return self.regions(h or self.scale / 100)[3]

    def _contains(self, shape, x, h):
        return shape.contains(x, h)

    def validate(self, h: float | None = None) -> bool:
        """Check the world; raise :class:`GeometryError` naming the bad part (else True)."""
        h = h or self.scale / 100
        dom = self.domain.manifold(h)
        vol = dom.volume()
        if not vol > 0:
            raise GeometryError("domain is empty (zero volume)")
        for name, o in self.obstacles.items():
            if not o.manifold(h).volume() > 0:
                raise GeometryError(f"obstacles[{name!r}] is empty (zero volume)")
        obs = self.regions(h)[1]
        for name, g in self.goals.items():
            gs = g.manifold(h)
            gv = gs.volume()
            if not gv > 0:
                raise GeometryError(f"goals[{name!r}] is empty (zero volume)")
            outside = (gs - dom).volume()
            if outside > 1e-6 * gv:
                raise GeometryError(f"goals[{name!r}] lies (partly) outside the domain: "
                                    f"{outside / gv:.0%} of its volume; move it inside")
            if (gs - obs).volume() <= 1e-6 * gv:
                raise GeometryError(f"goals[{name!r}] lies inside an obstacle; "
                                    "move it into free space")
        if self.regions(h)[3].volume() <= 1e-9 * vol:
            raise GeometryError("no free space is left: the obstacles and goals fill the domain")
        return True
