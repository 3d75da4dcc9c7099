"""Building a scene: fluid lattices, tanks with wall and dummy layers, gravity, probes.

Geometry convention (the one under which the discrete hydrostatic solution equals
ρ0 g (H − y)): boundary particles sit *on* the wall lines, the first fluid particles one dx
inside, and the free-surface (Dirichlet) particles on the water line. A tank of width W with
water depth H therefore holds fluid at x = dx … W − dx, y = dx … H.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np

from jisph.model import Model
from jisph.physics import Physics, Probe
from jisph.rigid import BodySpec
from jisph.scenes.geometry import (
    check_fluid_in_tanks,
    lattice,
    nearest,
    tank_particles,
)
from jisph.state import Kind

G = 9.81  # m/s²
DEFAULT_H_OVER_DX = Model().h_over_dx
#: the default cap on the adaptive step is this × dx/sqrt(g·depth): with the hl Laplacian a
#: larger step lets a period-2 pressure oscillation grow in still water (±5 % at twice it,
#: none at it, measured at dx = 5 and 10 mm; scenes/hydrostatic.py)
DT_MAX_FACTOR = 0.05


def constant_gravity(g: float = G) -> Callable:
    """Body force (0, −g) [m/s²], constant in time."""

    def gravity(t):
        return jnp.asarray([0.0, -g])

    gravity.description = f"constant g = {g}"
    return gravity


@dataclass
class _Block:
    r: np.ndarray
    kind: int
    u: np.ndarray
    lattice: np.ndarray | None = None  # fluid: the positions before jitter
    relax: bool = False
    held: np.ndarray | None = None  # fluid: particles the packing leaves on the lattice


@dataclass(frozen=True)
class Scene:
    """A built scene: initial particles (NumPy) and everything static the step needs."""

    name: str
    r: np.ndarray
    u: np.ndarray
    p: np.ndarray
    kind: np.ndarray
    wall_of: np.ndarray
    physics: Physics
    probes: tuple[Probe, ...]
    lower: tuple[float, float]
    upper: tuple[float, float]
    h_over_dx: float
    config: dict = field(default_factory=dict)
    theory: dict = field(default_factory=dict)  # probe name -> t [s] -> expected p [Pa]
    t_limit: tuple[float, str] | None = None  # (latest allowed t_end [s], why)
    body: BodySpec | None = None  # the rigid body of the BODY particles, if any

    @property
    def n(self) -> int:
        return int(self.r.shape[0])

    def count(self, kind: Kind) -> int:
        return int(np.sum(self.kind == kind))

    def summary(self) -> str:
        return (
            f"{self.name}: {self.n} particles ({self.count(Kind.FLUID)} fluid, "
            f"{self.count(Kind.WALL)} wall, {self.count(Kind.DUMMY)} dummy"
            + (f", {self.count(Kind.BODY)} body" if self.count(Kind.BODY) else "")
            + "), "
            f"dx = {self.physics.dx} m"
        )


class SceneBuilder:
    """Assemble a scene step by step; :meth:`build` validates it.

    dx: lattice spacing [m] (> 0); h_over_dx: smoothing length ratio in [1, 2], which sets the
    number of wall layers ceil(2h/dx); rho0: fluid density [kg/m³].
    """

    def __init__(
        self, *, dx: float, h_over_dx: float = DEFAULT_H_OVER_DX, rho0: float = 1000.0,
        name="custom",
    ):
        if not dx > 0:
            raise ValueError(f"dx = {dx} must be > 0 (metres)")
        if not 1.0 <= h_over_dx <= 2.0:
            raise ValueError(f"h_over_dx = {h_over_dx} is outside the allowed range [1, 2]")
        self.dx = float(dx)
        self.h_over_dx = float(h_over_dx)
        self.rho0 = float(rho0)
        self.name = name
        self._blocks: list[_Block] = []
        self._tanks: list[tuple[float, float, float, float, bool]] = []
        self._gravity: Callable | None = None
        self._nu = 0.0
        self._probes: list[tuple] = []
        self._domain_pad: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self._dt: float | None = None
        self._dt_max: float = math.inf
        self._pressure: Callable | None = None
        self._body: tuple[np.ndarray, np.ndarray, BodySpec] | None = None
        self.config: dict = {"dx": self.dx, "h_over_dx": self.h_over_dx, "rho0": self.rho0}

    @property
    def layers(self) -> int:
        """Boundary layers covering the support: ceil(2h/dx) (docs/method.md §3)."""
        return int(math.ceil(2.0 * self.h_over_dx - 1e-9))

    def add_fluid(
        self,
        lower,
        upper,
        *,
        jitter: float = 0.0,
        seed: int = 0,
        velocity: Callable[[np.ndarray], np.ndarray] | None = None,
        keep: Callable[[np.ndarray], np.ndarray] | None = None,
        relax: bool = False,
        calm_rows: int = 0,
    ) -> SceneBuilder:
        """Fluid particles on the lattice from ``lower`` to ``upper`` [m] (particle centres,
        both included). jitter ε in [0, 0.5): each particle is displaced by a uniform offset
        in ±ε·dx per axis, drawn with ``seed``. velocity: r (n, 2) → u (n, 2) [m/s].
        keep: r (n, 2) → (n,) bool, the points to keep (e.g. outside a body).
        relax: pack the jittered particles at build time so that their density is uniform
        again (:mod:`jisph.scenes.packing`; the settings and the result go into the config).
        calm_rows: the top rows of the block (a free surface at rest) left on the lattice,
        unjittered, and put back there after the packing, ≥ 0 (docs/method.md §9.1).
        """
        if not 0.0 <= jitter < 0.5:
            raise ValueError(f"jitter = {jitter} is outside the allowed range [0, 0.5)")
        if int(calm_rows) != calm_rows or calm_rows < 0:
            raise ValueError(f"calm_rows = {calm_rows} must be a whole number >= 0")
        r0 = lattice(lower, upper, self.dx)
        r = r0
        held = None
        if calm_rows:
            held = r0[:, 1] > r0[:, 1].max() - (calm_rows - 0.5) * self.dx
        if jitter > 0:
            rng = np.random.default_rng(seed)
            r = r0 + rng.uniform(-jitter, jitter, size=r0.shape) * self.dx
            if held is not None and not relax:  # relaxed: put back after the packing
                r = np.where(held[:, None], r0, r)
        if keep is not None:
            kept = np.asarray(keep(r), bool)
            r, r0 = r[kept], r0[kept]
            held = None if held is None else held[kept]
        u = np.zeros_like(r) if velocity is None else np.asarray(velocity(r), float)
        if u.shape != r.shape:
            raise ValueError(f"velocity(r) must return shape {r.shape}, got {u.shape}")
        self._blocks.append(_Block(r=r, kind=Kind.FLUID, u=u, lattice=r0, relax=relax,
                                   held=held))
        self.config.setdefault("fluid", []).append(
            {
                "lower": list(map(float, lower)),
                "upper": list(map(float, upper)),
                "jitter": jitter,
                "seed": seed,
                "relax": relax,
                "calm_rows": int(calm_rows),
            }
        )
        return self

    def add_tank(
        self, *, width: float, height: float, x0: float = 0.0, y0: float = 0.0, closed=False
    ):
        """A rectangular tank [m]: wall particles on x = x0, x = x0+width (up to y0+height) and
        y = y0 (width, and height if closed, a whole number of dx), with ceil(2h/dx) − 1 dummy
        layers outside; ``closed`` adds a lid at y0+height
        (a closed box has no free surface unless the fluid leaves room; its pressure then keeps
        its mean, docs/method.md §5.6). Several tanks may be added; each fluid particle must
        start inside one of them."""
        if not width > 0 or not height > 0:
            raise ValueError(f"tank width = {width} and height = {height} must be > 0 (metres)")
        # the walls are rows of the dx lattice started at x0: a side wall off the lattice
        # would get no wall particles, only the dummy layers beyond it
        for name, length in (("width", width), ("height", height))[: 2 if closed else 1]:
            cells = length / self.dx
            if abs(cells - round(cells)) > 1e-6:
                raise ValueError(
                    f"tank {name} = {length:.9g} m is {cells:.6g} dx: it must be a whole number "
                    f"of dx = {self.dx:.9g} m, so that the lattice puts a wall on both sides "
                    f"(nearest: {round(cells)} dx = {round(cells) * self.dx:.9g} m)")
        wall, dum = tank_particles(x0, y0, width, height, self.dx, self.layers, closed=closed)
        x1, y1 = x0 + width, y0 + height
        self._blocks.append(_Block(r=wall, kind=Kind.WALL, u=np.zeros_like(wall)))
        self._blocks.append(_Block(r=dum, kind=Kind.DUMMY, u=np.zeros_like(dum)))
        self._tanks.append((x0, y0, x1, y1, closed))
        tank = {"x0": x0, "y0": y0, "width": width, "height": height, "closed": closed}
        if "tank" in self.config:  # several tanks: all of them under "tanks"
            self.config["tanks"] = self.config.get("tanks", [self.config["tank"]]) + [tank]
        else:
            self.config["tank"] = tank
        return self

    def add_body(self, r, *, outer, spec: BodySpec) -> SceneBuilder:
        """A rigid body of particles at ``r`` [m] (n, 2) (docs/method.md §9.3). outer: (n,) bool,
        the
        layer that touches the fluid (a PPE unknown, like a wall particle); the others are
        dummies slaved to their nearest outer particle. Cover the kernel support: at least
        ceil(2h/dx) layers. spec: mass, inertia, free degrees of freedom. One body per scene."""
        if self._body is not None:
            raise ValueError("add_body: this scene already has a body (one per scene)")
        r = np.asarray(r, float)
        outer = np.asarray(outer, bool)
        if r.ndim != 2 or r.shape[1] != 2 or outer.shape != (len(r),) or not np.any(outer):
            raise ValueError("add_body: r must be (n, 2) and outer (n,) bool with an outer layer")
        self._body = (r, outer, spec)
        self._blocks.append(_Block(r=r, kind=Kind.BODY, u=np.tile(spec.velocity, (len(r), 1))))
        self.config["body"] = {
            "mass": spec.mass,
            "inertia": spec.inertia,
            "centre": list(spec.centre),
            "dof": list(spec.dof),
            "added_mass": spec.added_mass,
            "coupling": spec.coupling,
            "n": len(r),
        }
        return self

    def set_gravity(self, gravity: Callable | float | None) -> SceneBuilder:
        """Gravity: a float g [m/s²] for (0, −g), or t → (2,) body force, or None."""
        if isinstance(gravity, int | float):
            gravity = constant_gravity(float(gravity))
        self._gravity = gravity
        self.config["gravity"] = getattr(gravity, "description", repr(gravity))
        return self

    def set_viscosity(self, nu: float) -> SceneBuilder:
        """Kinematic viscosity ν [m²/s] (water 1e-6); 0 switches the term off."""
        if nu < 0:
            raise ValueError(f"nu = {nu} must be >= 0 (m²/s)")
        self._nu = float(nu)
        self.config["nu"] = nu
        return self

    def set_time_step(self, *, dt: float | None = None, dt_max: float | None = None):
        """Fixed step dt [s], or a cap dt_max [s] on the adaptive step. Without either, a scene
        with gravity gets the cap DT_MAX_FACTOR·dx/sqrt(|g(0)|·depth) at build (depth: the
        fluid's height, its particles' extent plus dx), the one the built-in tanks use."""
        if dt is not None and not dt > 0:
            raise ValueError(f"dt = {dt} must be > 0 (seconds)")
        if dt_max is not None and not dt_max > 0:
            raise ValueError(f"dt_max = {dt_max} must be > 0 (seconds)")
        self._dt = dt
        if dt_max is not None:
            self._dt_max = dt_max
        self.config.update({"dt": dt, "dt_max": None if dt_max is None else dt_max})
        return self

    def set_initial_pressure(self, fn: Callable[[np.ndarray], np.ndarray]) -> SceneBuilder:
        """Initial pressure p(r) [Pa] for the fluid (default 0)."""
        self._pressure = fn
        return self

    def pad_domain(self, left=0.0, right=0.0, bottom=0.0, top=0.0) -> SceneBuilder:
        """Room [m] the particles may move into beyond their initial bounding box."""
        self._domain_pad = (left, right, bottom, top)
        return self

    def probe_particle(self, name: str, near, kind: Kind | None = None) -> SceneBuilder:
        """Record the pressure of the particle (of ``kind``, if given) nearest to ``near``."""
        self._probes.append(("particle", name, tuple(map(float, near)), kind))
        return self

    def probe_point(self, name: str, point) -> SceneBuilder:
        """Record the kernel-interpolated (Shepard) pressure at ``point`` [m]."""
        self._probes.append(("point", name, tuple(map(float, point)), None))
        return self

    def probe_body(self, name: str, quantity: str, offset: float = 0.0) -> SceneBuilder:
        """Record a rigid-body quantity (jisph.rigid.BODY_QUANTITIES) minus ``offset``."""
        from jisph.rigid import BODY_QUANTITIES

        if quantity not in BODY_QUANTITIES:
            raise ValueError(f"quantity = {quantity!r} is not one of {', '.join(BODY_QUANTITIES)}")
        self._probes.append(("body", name, (quantity, float(offset)), None))
        return self

    def probe_extent(
        self, name: str, quantity: str, region, offset: float = 0.0
    ) -> SceneBuilder:
        """Record the largest x (``"max_x"``) or y (``"max_y"``) [m] of the fluid particles
        inside ``region`` = (x_min, y_min, x_max, y_max) [m], minus ``offset``."""
        from jisph.physics import FLUID_QUANTITIES

        if quantity not in FLUID_QUANTITIES:
            raise ValueError(
                f"quantity = {quantity!r} is not one of {', '.join(FLUID_QUANTITIES)}"
            )
        region = tuple(map(float, region))
        if len(region) != 4 or region[2] <= region[0] or region[3] <= region[1]:
            raise ValueError(f"region = {region} must be (x_min, y_min, x_max, y_max) with "
                             "x_max > x_min and y_max > y_min")
        self._probes.append(("extent", name, (quantity, region, float(offset)), None))
        return self

    def build(self) -> Scene:
        """Validate and freeze the scene."""
        if not self._blocks or not any(b.kind == Kind.FLUID for b in self._blocks):
            raise ValueError("the scene has no fluid particles: call add_fluid first")
        r = np.concatenate([b.r for b in self._blocks])
        u = np.concatenate([b.u for b in self._blocks])
        kind = np.concatenate([np.full(len(b.r), b.kind, np.int32) for b in self._blocks])
        fluid = kind == Kind.FLUID
        dx = self.dx
        if any(b.relax for b in self._blocks):
            from jisph.scenes.packing import relax_layout

            r_lat = np.concatenate([b.r if b.lattice is None else b.lattice for b in self._blocks])
            free = np.concatenate([np.full(len(b.r), b.relax) for b in self._blocks])
            calm = np.concatenate([np.zeros(len(b.r), bool) if b.held is None else b.held
                                   for b in self._blocks])
            r, report = relax_layout(r, r_lat, free, dx=dx, h_over_dx=self.h_over_dx,
                                     calm=calm if calm.any() else None)
            self.config["relaxation"] = report
        if self._tanks:
            check_fluid_in_tanks(r[fluid], r[~fluid], self._tanks, dx)
        wall_of = np.arange(len(r))
        dummies = np.flatnonzero(kind == Kind.DUMMY)
        walls = np.flatnonzero(kind == Kind.WALL)
        if len(dummies):
            wall_of[dummies] = walls[nearest(r[dummies], r[walls])]
        if self._body is not None:
            on_body = np.flatnonzero(kind == Kind.BODY)
            outer = on_body[self._body[1]]
            inner = on_body[~self._body[1]]
            if len(inner):
                wall_of[inner] = outer[nearest(r[inner], r[outer])]
        p = np.zeros(len(r))
        if self._pressure is not None:
            p[fluid] = np.asarray(self._pressure(r[fluid]), float)
        probes = []
        for kind_p, name, pt, pk in self._probes:
            if kind_p == "particle":
                cand = np.arange(len(r)) if pk is None else np.flatnonzero(kind == pk)
                if len(cand) == 0:
                    raise ValueError(f"probe {name!r}: no particle of kind {pk!r}")
                i = int(cand[nearest(np.asarray([pt]), r[cand])[0]])
                probes.append(Probe(name=name, index=i))
            elif kind_p == "extent":
                probes.append(Probe(name=name, quantity=pt[0], region=pt[1], offset=pt[2]))
            elif kind_p == "body":
                if self._body is None:
                    raise ValueError(f"probe {name!r}: the scene has no body (call add_body)")
                probes.append(Probe(name=name, quantity=pt[0], offset=pt[1]))
            else:
                probes.append(Probe(name=name, point=pt))
        names = [p_.name for p_ in probes]
        if len(set(names)) != len(names):
            raise ValueError(f"probe names must be unique, got {names}")
        dt_max = self._dt_max
        if self._dt is None and math.isinf(dt_max) and self._gravity is not None:
            g0 = float(np.linalg.norm(np.asarray(self._gravity(0.0), float)))
            depth = float(np.ptp(r[fluid, 1])) + dx
            if g0 > 0:
                dt_max = DT_MAX_FACTOR * dx / math.sqrt(g0 * depth)
                self.config["dt_max_derived"] = dt_max
        lo = r.min(axis=0) - np.array(self._domain_pad[0::2])
        hi = r.max(axis=0) + np.array(self._domain_pad[1::2])
        physics = Physics(
            dx=dx,
            rho0=self.rho0,
            nu=self._nu,
            gravity=self._gravity,
            dt=self._dt,
            dt_max=dt_max,
        )
        return Scene(
            name=self.name,
            r=r,
            u=u,
            p=p,
            kind=kind,
            wall_of=wall_of,
            physics=physics,
            probes=tuple(probes),
            lower=tuple(lo),
            upper=tuple(hi),
            h_over_dx=self.h_over_dx,
            config=dict(self.config),
            body=None if self._body is None else self._body[2],
        )
