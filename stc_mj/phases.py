"""Contact with the floor: which sites may touch it, and the schedule of stance and flight phases.

A motion with contact is planned on a given schedule (Witkin and Kass's Luxo jump: a crouch on
the floor, a push-off, a flight, a landing). In a stance phase the named sites rest on the floor
(z = floor, no slip) and the floor pushes on each of them with a force f = (f_x, f_y, f_z) in
world axes (N) inside the friction cone (f_z >= 0, |f_x|, |f_y| <= friction f_z); in a flight
phase no site touches and every force is 0. The forces are decision variables; the equations of
motion become qfrc_inverse - qfrc_actuator - sum_c J_c(q)^T f_c = 0.

Phase boundaries are mesh nodes. A node where a site's stance ends (take-off) or begins after a
flight (touchdown) belongs to the stance for the site's position (it is on the floor there) but
its force is 0 there: a real contact force rises from and falls to zero, it does not jump
(measured on the hopper's hop: with a force allowed at the take-off node the optimiser put a
spike of 12.5 x the weight there, an impulse no contact model reproduces).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

PHASE_KINDS = ("stance", "flight")
LANDINGS = ("at_rest", "impact")  # how a site lands: see Contact
BOUNDARY_TOL = 1e-9
ZERO_FORCE_AT_BOUNDARIES = True  # relative: a phase boundary this close to a node is that node


@dataclass(frozen=True)
class Contact:
    """The sites that may touch the floor, the Coulomb friction coefficient (-), the floor's
    height (m, world z) and the clearance (m) every contact site keeps above the floor in the
    middle of a stretch off it (a parabola in time, 0 at take-off and touchdown): without it
    the optimiser may skim a foot 0.5 mm over the floor through a whole "flight".

    landing: "at_rest" (a site lands with zero velocity, the floor's force rising from 0) or
    "impact" (it lands moving and the floor stops it at once with an impulse inside the
    friction cone: nlp/impact.py). impact_cost: with impacts, the weight of sum |Lambda_c|^2 /
    (M x 1 m/s)^2 added to the objective (the impulses measured against the whole body's
    momentum at 1 m/s; dimensionless): a softer landing than the objective alone would choose."""

    sites: tuple[str, ...]
    friction: float = 1.0
    floor: float = 0.0
    clearance: float = 0.0
    landing: str = "at_rest"
    impact_cost: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "sites", tuple(str(s) for s in self.sites))
        if not self.sites:
            raise ValueError("contact.sites: name at least one site")
        if len(set(self.sites)) != len(self.sites):
            raise ValueError(f"contact.sites: a site is named twice ({', '.join(self.sites)})")
        if not (math.isfinite(self.friction) and 0 < self.friction <= 10):
            raise ValueError(f"contact.friction must be in (0, 10] (got {self.friction!r})")
        if not math.isfinite(self.floor):
            raise ValueError(f"contact.floor must be a finite height in m (got {self.floor!r})")
        if not (math.isfinite(self.clearance) and 0 <= self.clearance <= 10):
            raise ValueError(f"contact.clearance must be in [0, 10] m (got {self.clearance!r})")
        if not (math.isfinite(self.impact_cost) and 0 <= self.impact_cost <= 1e6):
            raise ValueError(f"contact.impact_cost must be in [0, 1e6] (got {self.impact_cost!r})")
        if self.impact_cost > 0 and self.landing != "impact":
            raise ValueError('contact.impact_cost needs landing = "impact"')
        if self.landing not in LANDINGS:
            raise ValueError(
                f"contact.landing must be one of {', '.join(LANDINGS)} (got {self.landing!r})"
            )


@dataclass(frozen=True)
class Phase:
    """One phase of the schedule: kind "stance" (sites on the floor) or "flight" (none), its
    duration (s). A free phase lets the optimiser choose its duration in [min_duration,
    max_duration] (s; duration is then the starting guess and, with the other phases', fixes
    how many mesh intervals the phase has: one step length per phase)."""

    kind: str
    duration: float
    sites: tuple[str, ...] = ()
    free: bool = False
    min_duration: float | None = None
    max_duration: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "sites", tuple(str(s) for s in self.sites))
        if self.kind not in PHASE_KINDS:
            raise ValueError(
                f"phase kind '{self.kind}' is unknown; accepted: {', '.join(PHASE_KINDS)}"
            )
        if not (isinstance(self.duration, (int, float)) and math.isfinite(self.duration)):
            raise ValueError(f"phase duration must be a number of seconds (got {self.duration!r})")
        if self.duration <= 0:
            raise ValueError(f"phase duration must be > 0 s (got {self.duration})")
        if self.kind == "stance" and not self.sites:
            raise ValueError("a stance phase names the sites on the floor (sites = [...])")
        if self.kind == "flight" and self.sites:
            raise ValueError(f"a flight phase touches nothing (got sites {list(self.sites)})")
        bounds = (self.min_duration, self.max_duration)
        if not self.free:
            if bounds != (None, None):
                raise ValueError("phase min_duration / max_duration need free = true")
            return
        if None in bounds:
            raise ValueError(
                "a free phase needs min_duration and max_duration (s), the range it may take"
            )
        lo, hi = float(bounds[0]), float(bounds[1])  # type: ignore[arg-type]
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= self.duration <= hi):
            raise ValueError(
                f"a free phase needs 0 < min_duration <= duration <= max_duration (got "
                f"{lo:g} <= {self.duration:g} <= {hi:g} s)"
            )


def check_schedule(contact: Contact | None, phases: tuple[Phase, ...], duration: float) -> None:
    """Refuse a schedule that does not fit: phases without [contact], sites outside it, phase
    durations that do not add up to the motion's duration."""
    if not phases:
        if contact is not None:
            raise ValueError("contact: give the phases too (a list of stance and flight phases)")
        return
    if contact is None:
        raise ValueError("phases need contact (the sites that may touch and the friction)")
    for i, ph in enumerate(phases):
        unknown = [s for s in ph.sites if s not in contact.sites]
        if unknown:
            raise ValueError(
                f"phase {i + 1} ({ph.kind}): site '{unknown[0]}' is not a contact site; "
                f"contact sites: {', '.join(contact.sites)}"
            )
    total = sum(ph.duration for ph in phases)
    if abs(total - duration) > 1e-9 * max(duration, 1.0):
        raise ValueError(
            f"the phases last {total:.9g} s in all, the motion {duration:.9g} s: they must agree"
        )
    if all(ph.kind == "flight" for ph in phases):
        raise ValueError(
            "phases: every phase is a flight; drop [contact] for a contact-free motion"
        )
    free = [i for i, ph in enumerate(phases) if ph.free]
    if len(free) == 1:
        raise ValueError(
            f"phase {free[0] + 1} is the only free phase: the fixed ones and the duration fix "
            "it; free at least two"
        )


def with_durations(phases: tuple[Phase, ...], durations) -> tuple[Phase, ...]:
    """The phases with these durations (s; solved free durations), every other field kept."""
    return tuple(
        dataclasses.replace(ph, duration=float(d)) for ph, d in zip(phases, durations, strict=True)
    )


def boundaries(phases: tuple[Phase, ...]) -> np.ndarray:
    """Start of every phase and the end of the last, (nphase + 1,) s."""
    return np.concatenate([[0.0], np.cumsum([ph.duration for ph in phases])])


def fitting_partitions(phases: tuple[Phase, ...], duration: float, at_least: int) -> int:
    """The smallest number of partitions >= at_least that puts every boundary on a node (the
    durations read as decimals, to 1e-9 s)."""
    fracs = [Fraction(b / duration).limit_denominator(10**9) for b in boundaries(phases)[1:-1]]
    lcm = 1
    for f in fracs:
        lcm = lcm * f.denominator // math.gcd(lcm, f.denominator)
    return lcm * max(1, math.ceil(at_least / lcm))


def phase_nodes(phases: tuple[Phase, ...], duration: float, partitions: int) -> np.ndarray:
    """Index of the node where every phase starts and the last ends, (nphase + 1,).

    Raises ValueError naming the phase whose boundary is not a node of this mesh."""
    h = duration / partitions
    out = []
    for i, b in enumerate(boundaries(phases)):
        k = round(b / h)
        if abs(k * h - b) > BOUNDARY_TOL * max(duration, 1.0) * partitions:
            good = fitting_partitions(phases, duration, partitions)
            raise ValueError(
                f"phase {i + 1} ({phases[i].kind}) starts at t = {b:.9g} s, which is not a mesh "
                f"node at {partitions} partitions (h = {h:.6g} s); every phase boundary must be "
                f"a node: partitions = {good} fits"
            )
        out.append(k)
    out[-1] = partitions
    return np.array(out, int)


@dataclass(frozen=True, eq=False)
class PointSchedule:
    """The schedule at the points of one mesh.

    stance: (npts, nsite) bool, the site is on the floor at the point (pinned there);
    active: (npts, nsite) bool, the floor may push on it (stance but for take-off and
    touchdown nodes);
    stance_of: (npts, nsite) int, index of the stance phase holding the point for that site
    (-1: none; at a node shared by two stances, the later one);
    touchdown: (nsite,) list of point indices where a stance of the site begins after a flight;
    impacts: with landing "impact", (point index, sites on the floor there) of every node where
    a site lands (the impulse acts on every site in stance at that node).
    """

    stance: np.ndarray
    active: np.ndarray
    stance_of: np.ndarray
    touchdown: tuple[tuple[int, ...], ...]
    phase_start: np.ndarray  # (nphase + 1,) point index of every phase boundary
    impacts: tuple[tuple[int, tuple[int, ...]], ...] = ()


def point_schedule(
    contact: Contact, phases: tuple[Phase, ...], t: np.ndarray, is_node: np.ndarray, partitions: int
) -> PointSchedule:
    """Map the phases onto the points t (s) of a mesh with `partitions` intervals."""
    duration = float(t[-1])
    node_idx = np.flatnonzero(is_node)
    starts = node_idx[phase_nodes(phases, duration, partitions)]
    nsite = len(contact.sites)
    stance = np.zeros((t.size, nsite), bool)
    stance_of = np.full((t.size, nsite), -1, int)
    touch: list[list[int]] = [[] for _ in range(nsite)]
    for i, ph in enumerate(phases):
        if ph.kind != "stance":
            continue
        lo, hi = int(starts[i]), int(starts[i + 1])
        for s in ph.sites:
            j = contact.sites.index(s)
            if lo > 0 and not stance[lo, j]:
                touch[j].append(lo)  # lands here: it was not touching at this node
            stance[lo : hi + 1, j] = True
            stance_of[lo : hi + 1, j] = i
    active = stance.copy()
    last = t.size - 1
    for j in range(nsite):
        for k in np.flatnonzero(stance[:, j]):
            before = stance[k - 1, j] if k > 0 else True  # t = 0 and t = T: no neighbour
            after = stance[k + 1, j] if k < last else True
            if ZERO_FORCE_AT_BOUNDARIES and not (before and after):
                active[k, j] = False  # take-off or touchdown: the force is 0 there
    impacts: tuple[tuple[int, tuple[int, ...]], ...] = ()
    if contact.landing == "impact":
        lands = sorted({k for ks in touch for k in ks})
        impacts = tuple((k, tuple(np.flatnonzero(stance[k]).tolist())) for k in lands)
    return PointSchedule(stance, active, stance_of, tuple(tuple(x) for x in touch), starts, impacts)


def phase_at(phases: tuple[Phase, ...], t: float) -> str:
    """What the schedule does at time t (s), for overlays: "stance on heel, toe (2/4,
    0.5-0.6 s)", "flight (3/4, 0.6-0.9 s)"; "" without phases. At a boundary, the later phase."""
    if not phases:
        return ""
    b = boundaries(phases)
    i = int(np.clip(np.searchsorted(b, t, side="right") - 1, 0, len(phases) - 1))
    ph = phases[i]
    what = f"stance on {', '.join(ph.sites)}" if ph.kind == "stance" else "flight"
    return f"{what} ({i + 1}/{len(phases)}, {b[i]:.3g}-{b[i + 1]:.3g} s)"
