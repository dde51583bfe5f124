"""The 2D :class:`World`: a domain of :class:`~femnav.Shape` with named obstacles
and goals (``World`` with :class:`~femnav.Solid` parts makes a :class:`~femnav.World3D`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import manifold3d as m3d
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import GeometryError
from ._frame import MapFrame
from ._occupancy import occupancy_classes, occupancy_world
from ._parts import WorldParts
from ._polyops import ContourIndex
from ._shapes2d import Shape
from ._solids import Solid
from ._world3d import World3D

__all__ = ["World"]


def _origin(origin):
    try:
        o = tuple(float(v) for v in np.asarray(origin, float).reshape(-1))
    except (TypeError, ValueError):
        o = ()
    if len(o) not in (2, 3):
        raise GeometryError(f"origin={origin!r} must be (x, y) or (x, y, yaw)")
    return o


@dataclass(frozen=True, eq=False)
class World(WorldParts):
    """A domain with named obstacles and goal regions.

    ``World(domain, obstacles, goals)`` with 3D :class:`~femnav.Solid` parts
    returns a :class:`~femnav.World3D` (same methods: :meth:`regions`,
    :meth:`free_space`, :meth:`part_at`, :meth:`validate`).

    Parameters
    ----------
    domain : Shape
        The region the robot may move in; its edge is the part ``"wall"``.
    obstacles : dict of str to Shape
        Removed from the domain; overlapping obstacles are fine and parts
        outside the domain are clipped.
    goals : dict of str to Shape
        At least one; each must lie inside the domain and not inside an obstacle.
    frame : MapFrame, optional
        The raster map the world was built from (:meth:`from_occupancy`,
        :func:`femnav.load_map`), so that exports can align with it cell for cell.
    costs : dict of str to float, optional
        Boundary costs the world suggests for some of its parts (a map's
        ``"unknown"`` space); a :class:`~femnav.NavigationProblem` uses them for
        the parts its own ``costs`` do not name.

    Raises
    ------
    GeometryError
        When a goal lies outside the domain or inside an obstacle, when no free
        space is left, or on a malformed part.
    """

    domain: Shape
    obstacles: Mapping = field(default_factory=dict)
    goals: Mapping = field(default_factory=dict)
    frame: MapFrame | None = None
    costs: Mapping = field(default_factory=dict)

    def __new__(cls, *args: Any, **kwargs: Any) -> Any:
        """``World(domain=Solid, ...)`` builds a :class:`~femnav.World3D`."""
        domain = args[0] if args else kwargs.get("domain")
        if cls is World and isinstance(domain, Solid):
            return World3D(*args, **kwargs)
        return super().__new__(cls)

    def __post_init__(self):
        self._init_parts(Shape)
        if self.frame is not None and not isinstance(self.frame, MapFrame):
            raise GeometryError(f"frame must be a femnav MapFrame or None, got "
                                f"{type(self.frame).__name__}")
        if not isinstance(self.costs, Mapping):
            raise GeometryError(f"costs must be a mapping part name -> cost, got {self.costs!r}")
        bad = [k for k in self.costs if k not in self.part_names]
        if bad:
            raise GeometryError(f"costs names {bad[0]!r}, which is no part of the world; "
                                f"accepted: {self.part_names}")
        object.__setattr__(self, "costs", dict(self.costs))
        self.validate()

    @classmethod
    def from_occupancy(cls, grid: ArrayLike, resolution: float,
                       origin: ArrayLike = (0.0, 0.0, 0.0), *, rows: str = "bottom-up",
                       occupied: float = 0.65, free: float = 0.196,
                       unknown: str | float = "obstacle", inflate: float = 0.0,
                       simplify: float | None = None, min_area: float | None = None,
                       goals: Mapping | None = None) -> "World":
        """A world from an occupancy grid, in the map's frame.

        Parameters
        ----------
        grid : (rows, cols) array
            ``OccupancyGrid.data`` reshaped (int8: −1 unknown, 0–100), probabilities
            in [0, 1] (NaN unknown) or booleans (True occupied).
        resolution : float
            Metres per cell, > 0.
        origin : (x, y) or (x, y, yaw)
            The corner of cell (0, 0) of the origin row, as ``info.origin``.
        rows : {"bottom-up", "top-down"}
            ``"bottom-up"``: row 0 is the origin row (the message's order);
            ``"top-down"``: row 0 is the top row (an image's order).
        occupied, free : float
            Occupied when the probability is ≥ ``occupied``, free when ≤ ``free``,
            unknown in between (map_saver's rule).
        unknown : "obstacle", "free" or float
            Unknown cells as an obstacle part ``"unknown"`` (cost: the obstacles'
            unless the problem names it), as free space, or as the part
            ``"unknown"`` with this exit cost (kept in :attr:`costs`).
        inflate : float
            Grow every obstacle (not the map's edge) by this radius (metres).
        simplify : float, optional
            Douglas–Peucker tolerance of the outlines in metres; default a quarter
            cell, at most 0.35 cell (then no outline reaches a cell's centre).
        min_area : float, optional
            Obstacles (and holes in them) smaller than this (m²) are dropped, with a
            :class:`~femnav.FemnavWarning`; default one cell's area.
        goals : dict of str to (x, y, radius) or Shape
            At least one; each centre must lie in a free cell.

        Returns
        -------
        World
            With :attr:`frame` the map's :class:`~femnav.MapFrame`; obstacles named
            ``"obstacle_<row>_<col>"`` after their first cell.

        Raises
        ------
        InputError, GeometryError
            Naming the argument, or the cell of a bad value or a bad goal.
        """
        if rows not in ("bottom-up", "top-down"):
            raise GeometryError(f"rows={rows!r} must be 'bottom-up' (row 0 = origin row) or "
                                "'top-down' (row 0 = top row, as in an image)")
        classes = occupancy_classes(grid, occupied, free)
        if rows == "top-down":
            classes = classes[::-1]
        frame = MapFrame(resolution, classes.shape, _origin(origin))
        return occupancy_world(cls, np.ascontiguousarray(classes), frame, unknown=unknown,
                               inflate=inflate, simplify=simplify, min_area=min_area,
                               goals=goals)

    dim = 2

    @property
    def scale(self) -> float:
        """Size of the domain (largest side of its bounding box)."""
        b = self.domain.section(1e9).bounds()
        return max(b[2] - b[0], b[3] - b[1])

    def _realise(self, shape, h):
        return shape.section(h)

    def _union(self, regions):
        return m3d.CrossSection.batch_boolean(regions, m3d.OpType.Add) if regions \
            else m3d.CrossSection()

    def sections(self, segment_length: float, goal_segment_length: float | None = None
                 ) -> tuple[m3d.CrossSection, m3d.CrossSection, m3d.CrossSection,
                            m3d.CrossSection]:
        """Old name of :meth:`regions`."""
        return self.regions(segment_length, goal_segment_length)

    def _contains(self, shape, x, h):
        seg = h or self.scale / 2000
        # the shape's realised contours and their edge index, built once per (shape, h)
        cache = self.__dict__.setdefault("_contour_index", {})
        hit = cache.get((id(shape), seg))
        if hit is None or hit[0] is not shape:
            hit = cache[(id(shape), seg)] = (shape, ContourIndex(shape.section(seg).to_polygons()))
        return hit[1].contains(x)

    def part_at(self, x: ArrayLike, h: float | None = None,
                segment_length: float | None = None) -> NDArray[np.intp]:
        """Which part each point is in: index into :attr:`part_names`, or −1 if free.

        Goals take precedence over obstacles, obstacles over the wall (index 0,
        meaning outside the domain). Curves are realised with chords of ``h``
        (old name ``segment_length``; default: domain size / 2000).

        Parameters
        ----------
        x : (N, 2) float

        Returns
        -------
        (N,) int
        """
        return WorldParts.part_at(self, x, h if h is not None else segment_length)

    def free_space(self, segment_length: float | None = None) -> m3d.CrossSection:
        """The free space (domain − obstacles − goals) as a CrossSection."""
        return self.regions(segment_length or self.scale / 200)[3]

    def validate(self, segment_length: float | None = None) -> bool:
        """Check the world; raise :class:`GeometryError` naming the bad part (else True)."""
        seg = segment_length or self.scale / 200
        dom = self.domain.section(seg)
        area = dom.area()
        if not area > 0:
            raise GeometryError("domain is empty (zero area)")
        tol = 1e-9 * area
        obs = self._union([s.section(seg) for s in self.obstacles.values()])
        for name, g in self.goals.items():
            gs = g.section(seg)
            if not gs.area() > 0:
                raise GeometryError(f"goals[{name!r}] is empty (zero area)")
            outside = (gs - dom).area()
            if outside > 1e-6 * gs.area():
                raise GeometryError(
                    f"goals[{name!r}] lies (partly) outside the domain: "
                    f"{outside / gs.area():.0%} of its area; move it inside the domain")
            if (gs - obs).area() <= 1e-6 * gs.area():
                raise GeometryError(
                    f"goals[{name!r}] lies inside an obstacle; move it into free space")
        for name, o in self.obstacles.items():
            if not o.section(seg).area() > 0:
                raise GeometryError(f"obstacles[{name!r}] is empty (zero area)")
        free = self.regions(seg)[3]
        if free.area() <= tol:
            raise GeometryError("no free space is left: the obstacles and goals cover the domain")
        return True
