"""Models as data: which transforms a step composes, and their parameters (docs/method.md §1, §5–8).

A :class:`Model` is one frozen, validated pytree. Its differentiable float parameters
(:data:`PARAMETERS`: alpha_ds, kappa, beta) are its leaves, so the same object is traced,
vmapped and differentiated (docs/method.md §10); every other field is static and selects code
at trace time.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import numpy as np
from jax import Array

GRADIENTS = ("cisph", "gc")
LAPLACIANS = ("hl", "hl_kernel", "shao_lo")
DS_DIRECTIONS = ("pre_corrector", "velocity")
GC_SAFEGUARDS = ("identity", "blend")
WALL_ROWS = ("lumped", "plain")
GC_DENSITIES = ("rho0", "summation", "tension", "oger")
WALL_CONTACTS = ("continued", "solved", "compressive")
SURFACE_DIVR_DRY = ("include", "exclude")
SURFACE_RHO_DEEP_GATES = ("always", "tension", "interior")
WALL_FLUXES = ("body_force", "all")
WALL_SOURCES = ("relative", "normal")
WALL_SOURCES_BODY = ("as_walls", *WALL_SOURCES)
WALL_CONTINUATIONS = ("kinematic", "one_sided", "gradient")
BODY_REACTIONS = ("symmetric", "pairs")
PROJECTIONS = ("approximate", "exact")
PPE_SELF_TERMS = ("none", "lumped", "diagonal")


#: The model's leaves: the float parameters a step reads from its traced ``model`` argument.
#: alpha_ds: DS radius factor (docs/method.md §8); kappa: HL Laplacian factor (§5.3);
#: beta: free-surface density threshold (§6.1). All dimensionless.
PARAMETERS = ("alpha_ds", "kappa", "beta")


def _check_range(name: str, value: float, lo: float, hi: float, *, lo_open=False, hi_open=False):
    bad_lo = value <= lo if lo_open else value < lo
    bad_hi = value >= hi if hi_open else value > hi
    if bad_lo or bad_hi:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{name} = {value!r} is outside the allowed range {lb}{lo}, {hi}{rb}")


def _check_choice(name: str, value: str, allowed: tuple[str, ...]):
    if value not in allowed:
        raise ValueError(f"{name} = {value!r} is not one of {', '.join(allowed)}")


@dataclass(frozen=True, kw_only=True)
class Model:
    """A scheme: CISPH-HS-HL-ECS plus optional GC gradient and DS stabiliser.

    gradient: ``"cisph"`` (symmetric corrected, docs/method.md §5.4) or ``"gc"`` (Oger,
    docs/method.md §7).
    gc_density: the density in the GC gradient: ``"rho0"`` (default: the constant-density
        difference form, exact for linear p on any layout), ``"summation"`` (eq. 1 read with
        the summation density), ``"tension"`` (the summation density at particles under
        tension, p < 0, ρ0 elsewhere) or ``"oger"`` (Oger's (1/ρ_i) Σ V_j (p_j − p_i) L_i∇W),
        see :mod:`jisph.transforms.gc`.
    ds: apply the Dynamic Stabilizer after the corrector (docs/method.md §8).
    alpha_ds: DS radius d_ij = alpha_ds (d_i + d_j)/2, in (0, 1).
    ds_direction: reference direction ê_ij, ``"pre_corrector"`` (default) or ``"velocity"``.
    ds_width: 0 (default) for the paper's DS, a hard switch per pair; > 0 for its gradient mode
        (docs/method.md §8): the pair shift δ·[δ > 0, r_ij < d_ij] becomes
        w softplus(δ/w) σ((d_ij − r_ij)/w), w = ds_width·d_ij, smooth in α_ds and the positions.
        In [0, 0.5); keep it ≤ 0.02: from 0.05 the pairs at ordinary spacing add a spurious
        repulsion (measured, docs/method.md §8).
    laplacian: PPE Laplacian variant (docs/method.md §5.3); kappa its factor for ``"hl"`` (None: the
        lattice-consistent value, kernel.consistent_kappa(h_over_dx) = 0.4727 at h = 1.3dx).
    beta: free surface where ρ* < beta·ρ0 (docs/method.md §6.1), in (0, 1).
    surface_divr: also require ∇·r < surface_divr (in (0, 2]; default 1.5; None: the density
        test alone). ∇·r is 2 in a full support, ≈ 1.85 one row under a flat surface and
        ≈ 1.24 on it, and it moves much less than ρ when particles are displaced: with the
        density test alone, 12 % of the interior particles of a ±0.1 dx jittered layout and the
        whole row under a slowly drifting surface are flagged (docs/method.md §6.1). At contact
        lines ∇·r is 1.48 (flat wall) to 1.73 (against a convex hull): 1.7 everywhere lowers
        MODEL4's Table 1 errors but drops MODEL1's dam-break front through the floor
        (docs/validation.md, Contact lines), so the presets use it beside a body only.
    surface_divr_body: the ∇·r threshold instead of ``surface_divr`` for fluid particles with a
        body particle in their support (in (0, 2]; default 1.7; None: ``surface_divr`` there
        too; unused with surface_divr=None). The hull's convex, overhanging surface fills more
        of the support at the water line (∇·r ≈ 1.73 at rest, a/10) than a flat wall does
        (1.48): with 1.5 there MODEL4 churns beside a floating body and throws a particle out.
        A scene without a body is unchanged (docs/method.md §6.1).
    surface_divr_dry: whether the ∇·r of the surface test counts the dry boundary particles
        (a wall or body particle below βρ0 by its own density test, with its dummies):
        ``"exclude"`` (default) or ``"include"``. Counted, the dry wall above the water line
        fills the support of a contact-line particle to ∇·r ≈ 1.48 on the lattice, 0.02 under
        1.5, and a packed layout can put it over: that particle is then solved as interior at
        ten times its hydrostatic pressure and slides down the wall (docs/method.md §6.1).
        Left out, the contact line sits at ∇·r ≈ 1.0.
    surface_rho_deep: a solved particle with ρ* < surface_rho_deep·ρ0 is on the surface
        whatever its ∇·r (in (0, beta); None, the default: the two-criterion test alone).
        ∇·r ≈ 2ρ/ρ0 in a uniformly dilated support, so the ∇·r test keeps a strongly dilated
        particle, or one at the edge of a void, inside the fluid (docs/method.md §6.1).
    surface_rho_deep_gate: where surface_rho_deep applies: ``"always"`` (default) or
        ``"tension"``, only to a particle whose pressure p^n is negative, or ``"interior"``, only
        to one with no neighbour on the surface by the other tests. A fluid that thins inside
        is tearing; the row under a swelling surface thins first (docs/method.md §6.1).
    h_over_dx: smoothing length over spacing, in [1, 2]; default 1.4 (docs/method.md §3: at
        1.3 a square lattice under pressure is unstable to a shear of alternate rows with the
        CISPH gradient, at 1.5 the GC models lose accuracy).
    det_min: L_i falls back to I where det M_i < det_min (docs/method.md §5.4), in [0, 2); 0.3 by
        default. A value above every det M (≈ 0.97 in the bulk at h = 1.4 dx, a few % more
        where the fluid is compressed), e.g. 1.5, switches the correction off: the plain
        symmetric SPH gradient, which conserves momentum exactly.
    gc_safeguard: how GC treats near-singular M_i: ``"identity"`` (L = I) or ``"blend"``
        (L blended towards I as det M_i falls, see transforms.gc).
    det_blend: the width of ``"blend"`` as a fraction of det_min: L goes from I at det_min to
        M⁻¹ at (1 + det_blend)·det_min, in (0, 10], default 1. A narrow blend (0.05) with
        ``ds_width`` is DS's gradient mode's partner (docs/method.md §8): with ``"identity"``
        the switch at det_min makes the loss jump.
    ecs: include the error-compensating source (docs/method.md §5.2).
    wall_rows: ``"lumped"`` (dummies slaved to their wall particle inside the PPE, their rows
        added to the wall's; default) or ``"plain"`` (dummy columns dropped), see ppe.System.
    wall_contact: a wall particle with a free-surface fluid particle in its support:
        ``"continued"`` (default: not solved for, it takes the pressure continued from the
        fluid, so a receding film is never held by tension; docs/method.md §6.2),
        ``"solved"`` (an unknown like the rest of the wall; quieter in still water) or
        ``"compressive"`` (every boundary particle with fluid in its support, dry or at the
        contact line, is solved for; those that come out under tension are given the continued
        pressure and the PPE is solved again, once: a wall that pushes back a film or a jet
        running into it and never holds one that leaves; docs/method.md §6.2).
    wall_flux: with lumped wall rows, which part of a fluid–boundary pair term of the HS source
        the wall row carries: ``"body_force"`` (default: the part Δt·b of u* that the body force
        adds, so that the hydrostatic field stays the exact solution; the rest of the relative
        velocity is shared by both rows like any pair term) or ``"all"`` (the whole pair term,
        twice, in the wall row and none in the fluid row). With ``"all"`` the fluid next to a wall
        is blind to its own motion along and towards the wall, and a 2dx zigzag of the wall
        pressures grows under a free surface (dam break at a/40: ±300 Pa by 30 ms, a particle
        through the wall at 0.13 s; still water: 5× the pressure noise), docs/method.md §6.2.
    wall_source: what a boundary row's HS source sees of the fluid's motion besides the body
        force (with ``wall_flux="body_force"``): ``"relative"`` (default) the whole relative
        velocity u_b − u_f, like any pair term; ``"normal"`` only its component along the
        wall's outward normal, so that fluid sliding along a wall is not pushed back by the
        wall particles ahead of it, which see it approach (docs/method.md §6.2).
    wall_source_body: the same choice for the boundary rows of a force-coupled rigid body's
        hull: ``"as_walls"`` (default) whatever ``wall_source`` is, ``"relative"`` or
        ``"normal"`` (docs/method.md §9.3); scenes without a body are unaffected.
    wall_continuation: the pressure of dry and contact-line boundary particles, continued from
        each fluid neighbour f: ``"kinematic"`` (default) the larger of p_f + ∇p_f·(r_b − r_f),
        along the fluid's own gradient (right where the fluid falls freely along the wall), and
        p_f + ρ0 (b − a_b)·(r_b − r_f) + (ρ0/Δt) [(u_b − u_f)·n_b]₊ [(r_f − r_b)·n_b]₊, the
        projection's wall condition ∂p/∂n = (ρ0/Δt)(u* − u_b)·n (hydrostatic at rest; the
        approach term only for a free-surface f closing on a tank wall, which has no PPE row of
        its own to see it; a floating body's hull keeps the one-sided value); ``"one_sided"``
        the same without the approach term, which lets a surface particle run into a continued
        wall unopposed (dam break, MODEL1: through the floor under the front at 4 of 8
        resolutions from a/20 to a/50); ``"gradient"`` the
        first alone, which leaves a film one particle thick on a floor (every particle at
        p = 0) unsupported: in the dam break at a/40 MODEL1 loses the surge front's tip through
        the floor at t = 0.225 s (docs/method.md §6.2).
    body_reaction: which fluid–body pair terms a rigid body takes with the GC gradient
        (docs/method.md §9.3): ``"symmetric"`` (default) the conservative V_j (p_i + p_j)/ρ0
        L_i∇W, which carry the buoyancy; ``"pairs"`` the exact reaction of GC's
        V_j (p_j − p_i)/ρ0 L_i∇W, which conserves fluid + body momentum but gives a body in still
        water almost no buoyancy. The CISPH gradient's pair terms are both at once.
    projection_passes: how many times the step projects u* (docs/method.md §5.8), in [1, 4];
        1 (default) is the paper's single PPE solve. Each further pass solves the same PPE for a
        pressure increment whose source is the HS divergence left in the corrected velocity.
    projection: ``"approximate"`` (default, the paper's: the HL Laplacian stands for the
        divergence of the corrector's gradient) or ``"exact"`` (docs/method.md §5.8: the PPE's
        operator is that divergence itself, D(G p), solved by GMRES from the HL solution; for
        scenes without walls or bodies).
    ppe_self_term: whether the PPE's operator takes in the divergence of the CISPH gradient's
        self term 2 p_i S_i/ρ_i² (docs/method.md §5.7), CISPH only: ``"none"`` (default, the
        paper's HL operator, which knows nothing of it), ``"lumped"`` (its column sums on the
        diagonal: the net divergence a pressure drives through the self term, exactly) or
        ``"diagonal"`` (its own diagonal, half of that). Either vanishes where the support is
        a full lattice (S_i = 0). Without it a pressure mode deep in a disordered fluid is
        over-corrected each step, the more the deeper the fluid is in dx: the period-2 mode
        that stops MODEL1's dam break at a/45.
    courant: C_u in Δt = C_u dx / max|u| (docs/method.md §4), in (0, 1].
    clamp_negative: clamp negative pressure to 0 after the solve (off by default).
    shifting: Fickian particle-shifting coefficient A (Lind et al. 2012) applied after the
        corrector and DS, in [0, 100]; 0 (default, the paper's method) switches it off.
    nu_num: numerical viscosity [m²/s] added to the scene's kinematic viscosity, in [0, 0.1];
        0 (default, the paper's method) adds none. It damps the still-water instability
        (docs/validation.md, *Quiet still water*): ≈ 2e-3 at dx = 5 mm; the growth rate scales as
        sqrt(g/dx) and the damping as ν/dx², so the value needed scales as dx^1.5.
    density_relaxation: γ of the PPE source −γ e/Δt² that relaxes density errors at rest,
        where ECS vanishes, in [0, 1]; 0 (default) adds none.
    surface_mirror: complete the supports cut by the free surface with mirror particles that
        carry p = −p_i (docs/validation.md, *Mirror-consistent surface*): the PPE row of a
        particle next to the surface gets 2·a_missing on its diagonal, and its gradient uses the
        full-lattice L with volumes m/ρ0. Off by default (not the paper's method); ``hl``
        Laplacian only.
    """

    name: str = "custom"
    gradient: str = "cisph"
    ds: bool = False
    alpha_ds: float = 0.85
    ds_direction: str = "pre_corrector"
    ds_width: float = 0.0
    laplacian: str = "hl"
    kappa: float | None = None
    beta: float = 0.97
    surface_divr: float | None = 1.5
    surface_divr_body: float | None = 1.7
    surface_divr_dry: str = "exclude"
    surface_rho_deep: float | None = None
    surface_rho_deep_gate: str = "always"
    h_over_dx: float = 1.4
    det_min: float = 0.3
    gc_safeguard: str = "identity"
    det_blend: float = 1.0
    ecs: bool = True
    wall_rows: str = "lumped"
    courant: float = 0.1
    clamp_negative: bool = False
    shifting: float = 0.0
    nu_num: float = 0.0
    density_relaxation: float = 0.0
    surface_mirror: bool = False
    gc_density: str = "rho0"
    wall_contact: str = "continued"
    wall_flux: str = "body_force"
    wall_source: str = "relative"
    wall_source_body: str = "as_walls"
    wall_continuation: str = "kinematic"
    body_reaction: str = "symmetric"
    projection_passes: int = 1
    projection: str = "approximate"
    ppe_self_term: str = "none"

    def __post_init__(self):
        _check_choice("gradient", self.gradient, GRADIENTS)
        _check_choice("laplacian", self.laplacian, LAPLACIANS)
        _check_choice("ds_direction", self.ds_direction, DS_DIRECTIONS)
        _check_choice("gc_safeguard", self.gc_safeguard, GC_SAFEGUARDS)
        _check_choice("wall_rows", self.wall_rows, WALL_ROWS)
        _check_choice("gc_density", self.gc_density, GC_DENSITIES)
        _check_choice("wall_contact", self.wall_contact, WALL_CONTACTS)
        _check_choice("surface_divr_dry", self.surface_divr_dry, SURFACE_DIVR_DRY)
        _check_choice("surface_rho_deep_gate", self.surface_rho_deep_gate,
                      SURFACE_RHO_DEEP_GATES)
        _check_choice("wall_flux", self.wall_flux, WALL_FLUXES)
        _check_choice("wall_source", self.wall_source, WALL_SOURCES)
        _check_choice("wall_source_body", self.wall_source_body, WALL_SOURCES_BODY)
        for name in ("wall_source", "wall_source_body"):
            if getattr(self, name) == "normal" and self.wall_flux != "body_force":
                raise ValueError(f"{name} = 'normal' needs wall_flux = 'body_force' (got "
                                 f"{self.wall_flux!r}): it acts on the part beside the body "
                                 "force")
        _check_choice("wall_continuation", self.wall_continuation, WALL_CONTINUATIONS)
        _check_choice("body_reaction", self.body_reaction, BODY_REACTIONS)
        _check_range("alpha_ds", self.alpha_ds, 0.0, 1.0, lo_open=True, hi_open=True)
        _check_range("ds_width", self.ds_width, 0.0, 0.5, hi_open=True)
        if self.kappa is not None:
            _check_range("kappa", self.kappa, 0.0, 2.0, lo_open=True)
        _check_range("beta", self.beta, 0.0, 1.0, lo_open=True, hi_open=True)
        _check_range("h_over_dx", self.h_over_dx, 1.0, 2.0)
        if self.surface_divr is not None:
            _check_range("surface_divr", self.surface_divr, 0.0, 2.0, lo_open=True)
        if self.surface_rho_deep is not None:
            _check_range("surface_rho_deep", self.surface_rho_deep, 0.0, self.beta,
                         lo_open=True, hi_open=True)
        elif self.surface_rho_deep_gate != "always":
            raise ValueError(f"surface_rho_deep_gate = {self.surface_rho_deep_gate!r} gates the "
                             "surface_rho_deep rule: set surface_rho_deep too (in (0, beta))")
        if self.surface_divr_body is not None:
            _check_range("surface_divr_body", self.surface_divr_body, 0.0, 2.0, lo_open=True)
        _check_range("det_min", self.det_min, 0.0, 2.0, hi_open=True)
        _check_range("det_blend", self.det_blend, 0.0, 10.0, lo_open=True)
        _check_range("courant", self.courant, 0.0, 1.0, lo_open=True)
        _check_range("shifting", self.shifting, 0.0, 100.0)
        _check_range("nu_num", self.nu_num, 0.0, 0.1)
        _check_range("density_relaxation", self.density_relaxation, 0.0, 1.0)
        _check_choice("projection", self.projection, PROJECTIONS)
        if self.projection == "exact" and self.projection_passes != 1:
            raise ValueError(f"projection = 'exact' solves the projection itself: "
                             f"projection_passes = {self.projection_passes!r} must be 1")
        if (isinstance(self.projection_passes, bool) or not isinstance(self.projection_passes, int)
                or not 1 <= self.projection_passes <= 4):
            raise ValueError(f"projection_passes = {self.projection_passes!r} must be a whole "
                             "number in [1, 4]")
        _check_choice("ppe_self_term", self.ppe_self_term, PPE_SELF_TERMS)
        if self.ppe_self_term != "none" and (self.gradient != "cisph" or self.surface_mirror):
            raise ValueError(f"ppe_self_term = {self.ppe_self_term!r} is the CISPH gradient's self "
                             "term: it needs gradient = 'cisph' and surface_mirror = False (got "
                             f"gradient = {self.gradient!r}, surface_mirror = "
                             f"{self.surface_mirror!r})")
        if self.surface_mirror and self.laplacian != "hl":
            raise ValueError(
                f"surface_mirror = True needs laplacian = 'hl' (got {self.laplacian!r})"
            )
        if self.ds and self.courant > 1.0 - self.alpha_ds + 1e-12:  # C_u = 1 − α_ds is allowed
            # docs/method.md §4: ordinary motion must not trigger DS.
            raise ValueError(
                f"courant = {self.courant} must be <= 1 - alpha_ds = {1 - self.alpha_ds:.3g} "
                "when DS is on"
            )

    @property
    def kappa_value(self) -> float | Array:
        """κ as the step uses it: the field, or the lattice-consistent value where it is None."""
        from jisph.kernel import consistent_kappa

        return consistent_kappa(self.h_over_dx) if self.kappa is None else self.kappa

    def gradient_mode(self, *, ds_width: float = 0.01, det_blend: float = 0.05) -> Model:
        """This model with its switches smoothed for differentiating a loss over a long
        rollout (docs/method.md §8): DS's pair switch (``ds_width``, with DS) and GC's det_min
        switch (``gc_safeguard="blend"`` of width ``det_blend``, with GC). Without them the loss
        jumps where a pair or a particle crosses its threshold at some step."""
        changes: dict = {}
        if self.ds:
            changes["ds_width"] = ds_width
        if self.gradient == "gc":
            changes.update(gc_safeguard="blend", det_blend=det_blend)
        return self.replace(**changes)

    def replace(self, **changes) -> Model:
        """A copy with some fields changed, validated again (concrete values only)."""
        return dataclasses.replace(self, **changes)

    def with_values(self, **values) -> Model:
        """A copy with some of :data:`PARAMETERS` set to numbers or traced arrays, unvalidated.

        This is how a traced or differentiated parameter enters a model (a tracer has no value
        to check); :meth:`validated` checks concrete values, the driver does so before a run.
        """
        unknown = set(values) - set(PARAMETERS)
        if unknown:
            raise ValueError(f"with_values: {', '.join(sorted(unknown))} not among the model's "
                             f"parameters {', '.join(PARAMETERS)}")
        leaves, treedef = jax.tree_util.tree_flatten(self)
        named = dict(zip(PARAMETERS, leaves, strict=True)) | values
        return jax.tree_util.tree_unflatten(treedef, [named[n] for n in PARAMETERS])

    def validated(self) -> Model:
        """This model with its parameters as Python floats, checked as a new one would be
        (ranges, and C_u <= 1 - alpha_ds when DS is on). Raises on a traced parameter."""
        values = {}
        for n in PARAMETERS:
            v = getattr(self, n)
            if v is not None:
                values[n] = float(np.asarray(v))
        return dataclasses.replace(self, **values)

    def hull_source(self) -> str:
        """The ``wall_source`` a rigid body's hull rows use (``wall_source_body`` resolved)."""
        return self.wall_source if self.wall_source_body == "as_walls" else self.wall_source_body

    def same_scheme(self, other: Model) -> bool:
        """Whether ``other`` differs from this model at most in its parameters' values."""
        return jax.tree_util.tree_structure(self) == jax.tree_util.tree_structure(other)

    def describe(self) -> str:
        scheme = "CISPH-HS-HL-ECS" if self.ecs else "CISPH-HS-HL"
        if self.gradient == "gc":
            scheme += "-GC"
        if self.ds:
            scheme += "-DS"
        extras = [
            f"{name} {value:g}"
            for name, value in (("shifting", self.shifting), ("nu_num", self.nu_num),
                                ("density_relaxation", self.density_relaxation))
            if value > 0
        ] + (["surface mirror"] if self.surface_mirror else []) + (
            [f"{self.projection_passes} projection passes"] if self.projection_passes > 1 else []
        ) + (["exact projection"] if self.projection == "exact" else []) + (
            [f"PPE self term ({self.ppe_self_term})"] if self.ppe_self_term != "none" else [])
        return scheme + (f" + {', '.join(extras)}" if extras else "")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


_STATIC_FIELDS = tuple(f.name for f in dataclasses.fields(Model) if f.name not in PARAMETERS)


def _flatten(m: Model):
    return (m.alpha_ds, m.kappa_value, m.beta), tuple(getattr(m, n) for n in _STATIC_FIELDS)


def _unflatten(static, leaves) -> Model:
    # no __post_init__: leaves may be tracers, or jax's placeholders
    m = object.__new__(Model)
    for n, v in zip(_STATIC_FIELDS, static, strict=True):
        object.__setattr__(m, n, v)
    for n, v in zip(PARAMETERS, leaves, strict=True):
        object.__setattr__(m, n, v)
    return m


jax.tree_util.register_pytree_node(Model, _flatten, _unflatten)

MODEL1 = Model(name="MODEL1")
MODEL2 = Model(name="MODEL2", gradient="gc")
MODEL3 = Model(name="MODEL3", ds=True)
MODEL4 = Model(name="MODEL4", gradient="gc", ds=True)

PRESETS: dict[str, Model] = {m.name: m for m in (MODEL1, MODEL2, MODEL3, MODEL4)}


def get_model(name: str | Model, **overrides) -> Model:
    """A preset by name (case-insensitive), with optional field overrides."""
    if isinstance(name, Model):
        base = name
    else:
        key = str(name).upper()
        if key not in PRESETS:
            raise ValueError(f"model = {name!r} is not one of {', '.join(PRESETS)}")
        base = PRESETS[key]
    unknown = set(overrides) - {f.name for f in dataclasses.fields(Model)}
    if unknown:
        raise ValueError(f"unknown model option(s): {', '.join(sorted(unknown))}")
    return base.replace(**overrides) if overrides else base


def parse_overrides(items: list[str] | tuple[str, ...]) -> dict:
    """Model overrides from ``FIELD=VALUE`` strings (the CLI's ``--set``), each value converted
    to its field's type: ``beta=0.9``, ``ds=true``, ``laplacian=shao_lo``, ``kappa=none``."""
    fields = {f.name: f for f in dataclasses.fields(Model)}
    out: dict = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key, raw = key.strip(), raw.strip()
        if not sep or key not in fields:
            raise ValueError(
                f"--set {item!r}: expected FIELD=VALUE with FIELD one of {', '.join(fields)}"
            )
        default = fields[key].default
        if raw.lower() == "none":
            out[key] = None
        elif isinstance(default, bool):
            if raw.lower() not in ("true", "false", "1", "0"):
                raise ValueError(f"--set {item!r}: {key} takes true or false")
            out[key] = raw.lower() in ("true", "1")
        elif isinstance(default, str):
            out[key] = raw
        elif isinstance(default, int):
            try:
                out[key] = int(raw)
            except ValueError:
                raise ValueError(f"--set {item!r}: {key} takes a whole number") from None
        else:
            try:
                out[key] = float(raw)
            except ValueError:
                raise ValueError(f"--set {item!r}: {key} takes a number") from None
    return out

