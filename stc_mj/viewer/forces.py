"""Floor-force arrows at the contact sites, for the viewer and the renderer.

A motion with contact phases carries the plan's floor force on every contact site
(`Trajectory.contact_force`, N, world axes) and, once validated, MuJoCo's force on the same
sites in the stabilised replay with contacts on (replay.npz's `contact_force`). At a playback
time both are drawn as arrows from the sites of the pose on screen: the plan's green, MuJoCo's
magenta (the colours of the ghost and traces), MuJoCo's a little off the plane towards the
default camera so that equal forces show as two arrows side by side.

An arrow's length is its force as a share of the weight m g times ARROW_PER_WEIGHT of the
model's extent (MuJoCo's `stat.extent`): 0.15 x 1.6 m = 0.24 m for the whole weight on the
hopper. The plan's force between its points is linear (as the judge compares it); MuJoCo's is
the one measured at the last physics step at or before the time (it acts over that step).
MuJoCo's own contact drawing (mjVIS_CONTACTFORCE) needs live contacts in the MjData; playback
poses the model with contacts off, so the stored forces are drawn instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..validation.contact_sites import site_ids
from .colours import PLAN_RGBA, REPLAY_RGBA
from .playback import Run
from .scene import Style, add_connector

ARROW_PER_WEIGHT = 0.15  # arrow length of a force m g, share of the model's extent
ARROW_RADIUS = 0.006  # shaft radius, share of the model's extent
SMALLEST = 1e-3  # forces below this share of m g are not drawn (flight: exactly 0)


@dataclass(frozen=True, eq=False)
class ContactArrows:
    """The contact sites of a run and the scale of their force arrows.

    Attributes:
        run: the run (its plan's contact_force, and its replay's when validated).
        sites: (nsites,) MuJoCo site ids, in contact_force's order.
        weight_n: the model's weight m g, N.
        metres_per_newton: arrow length per N of force.
        radius: the arrows' shaft radius, m.
        replay_dy: m, MuJoCo's arrows are drawn this far off along y.
    """

    run: Run
    sites: np.ndarray
    weight_n: float
    metres_per_newton: float
    radius: float
    replay_dy: float

    def forces_at(self, t: float) -> tuple[np.ndarray, np.ndarray | None]:
        """(planned (nsites, 3), replayed (nsites, 3) or None) floor forces at t (s), N."""
        traj = self.run.solution.trajectory
        planned = traj.contact_force_at(np.array([t]))[0]
        rep = self.run.replay
        if rep is None or rep.contact_force is None:
            return planned, None
        k = int(np.clip(np.searchsorted(rep.t, t, side="right") - 1, 0, rep.t.size - 1))
        return planned, rep.contact_force[k]

    def draw(self, scene: mujoco.MjvScene, data: mujoco.MjData, t: float) -> int:
        """Append the arrows at time t from the sites of data's pose (site_xpos must be
        current); returns the number of arrows added."""
        planned, replayed = self.forces_at(t)
        added = 0
        pairs = [(planned, PLAN_RGBA, 0.0)]
        if replayed is not None:
            pairs.append((replayed, REPLAY_RGBA, self.replay_dy))
        for forces, rgba, dy in pairs:
            for i, site in enumerate(self.sites):
                f = forces[i]
                if not np.all(np.isfinite(f)) or np.linalg.norm(f) < SMALLEST * self.weight_n:
                    continue
                p0 = data.site_xpos[site] + np.array([0.0, dy, 0.0])
                p1 = p0 + f * self.metres_per_newton
                arrow = mujoco.mjtGeom.mjGEOM_ARROW
                added += add_connector(scene, arrow, p0, p1, self.radius, rgba)
        return added


def contact_arrows(
    run: Run, model: mujoco.MjModel, style: Style | None = None
) -> ContactArrows | None:
    """The arrows of a run with contact phases; None for a contact-free motion."""
    style = Style() if style is None else style
    p = run.solution.problem
    if p.contact is None or run.solution.trajectory.contact_force is None:
        return None
    ids = site_ids(model, p.contact.sites)  # ValueError naming a site the model lacks
    weight = float(mujoco.mj_getTotalmass(model) * np.linalg.norm(model.opt.gravity))
    extent = float(model.stat.extent)
    return ContactArrows(
        run=run,
        sites=ids,
        weight_n=weight,
        metres_per_newton=ARROW_PER_WEIGHT * extent / weight,
        radius=ARROW_RADIUS * extent,
        replay_dy=style.replay_trace_dy,
    )
