"""Objectives: integrals over the motion, approximated with the transcription's quadrature.

power (the thesis's MPA): J = integral over [0, T] of P(t)^2 dt, in W^2.s, where
P = sum_j F_j * w_j is the total mechanical power of the actuators (spring torque F_j = k_j (r_j -
theta_j) in N.m times the joint's angular velocity w_j in rad/s). The thesis reports "(J/s)^2
accumulated over time" without saying whether it multiplies by the step; compare shapes, not values.
"""

from __future__ import annotations

import casadi as ca

from .symbolic import SymbolicModel
from .transcription import Layout, Points


def power_integrand(sym: SymbolicModel, lay: Layout, p: Points) -> ca.MX:
    """P(t)^2 at every point, (1, npts), W^2."""
    return sym.power.map(lay.npts)(p.q, p.v, p.ctrl) ** 2


INTEGRANDS = {"power": power_integrand}


def objective_expression(name: str, sym: SymbolicModel, lay: Layout, p: Points) -> ca.MX:
    try:
        integrand = INTEGRANDS[name]
    except KeyError:
        raise ValueError(f"unknown objective '{name}'; accepted: {', '.join(INTEGRANDS)}") from None
    return ca.dot(ca.DM(lay.weights), ca.vec(integrand(sym, lay, p)))
