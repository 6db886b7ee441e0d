"""How to solve a problem: mesh, transcription, backend, solver settings; and a `Scenario`, a
problem with the options it is meant to be solved with (a thesis example, a scenario file).

Every field of `SolveOptions` is one command-line flag of `stc-mj solve` (`FLAGS`), so the CLI,
scenario files and Python say the same thing the same way.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

from .ipopt_options import check_ipopt_option
from .problem import Problem
from .rollout import check_schedule
from .transcription import TRANSCRIPTIONS as _TRANSCRIPTIONS

if TYPE_CHECKING:
    from .scenario.expect import Expectations

MAX_PARTITIONS = 4096
BACKENDS = ("mujoco", "symbolic")  # dynamics/: MuJoCo's inverse dynamics, or the Lagrangian
HESSIANS = ("auto", "exact", "limited-memory")
LOWER_BOUNDS = ("try", "off")  # nlp/lower_bound.py
MIDPOINT_CTRLS = ("auto", "free", "linear")  # Hermite-Simpson's midpoint controls
GUESSES = ("auto", "linear", "base_path", "com_path", "ballistic", "rollout")  # guesses.py
TRANSCRIPTIONS = tuple(_TRANSCRIPTIONS)  # the registry in transcription/


@dataclass(frozen=True, kw_only=True)
class SolveOptions:
    """Settings of one solve; frozen and hashable.

    partitions: mesh intervals N (the step is duration / N s), in [2, MAX_PARTITIONS].
    transcription: one of TRANSCRIPTIONS. backend: one of BACKENDS ("mujoco": MuJoCo's inverse
    dynamics; "symbolic": an independent Lagrangian derivation, planar chains only).
    hessian: "exact" (symbolic: automatic differentiation; mujoco: central differences of
    MuJoCo's Jacobians), "limited-memory" (IPOPT's L-BFGS) or "auto" (= exact).
    guess: the initial guess (guesses.py); ctrl_guess: the controls' start (None: 0 clipped into
    the bounds), one per actuator; rollout_ctrl: guess "rollout"'s control schedule, rows (t s,
    u_1 .. u_nu), each held until the next row (rollout.py). max_iter, tol: IPOPT's
    iteration limit and tolerance.
    ipopt: further IPOPT options, name -> value, from the allow-list of ipopt_options.py
    (numerical and algorithmic options only: nothing that loads a library or writes a file);
    stored as sorted pairs, `ipopt_options` gives a dict.
    midpoint_ctrl: Hermite-Simpson's interval-midpoint controls, "free" (own variables),
    "linear" (the mean of the interval's end controls, as OpenSim Moco does by default) or
    "auto" (`midpoint_ctrl_for`: linear without contact phases in the default mode, else free).
    ctrl_rate_weight: weight of integral |du/dt / span|^2 dt (s^-1, span = ctrl_upper -
    ctrl_lower) added to the objective and reported apart (Solution.objective_regulariser);
    0 adds nothing; None (the default) chooses it where the answer is compared with the motion
    with every control at 0 (a path objective, lower_bound "try"; nlp/needed.py): the answer
    is solved again from itself with the weight RATE_PER_OBJECTIVE (5e-7) x |its objective|;
    elsewhere 0. The weight used is Solution.ctrl_rate_weight. Contact problems carry their
    own rate cost, of the controls and of the floor forces (nlp/build.py): its weight is
    ctrl_rate_weight when given, else RATE_REGULARISATION (1e-5).
    lower_bound: "try" first looks for a motion with every control at 0 where that would be
    the objective's exact optimum (power, force, effort: objective 0; nlp/lower_bound.py);
    "off" solves the NLP as stated.
    """

    partitions: int = 32
    transcription: str = "hermite_simpson"
    backend: str = "mujoco"
    hessian: str = "auto"
    guess: str = "auto"
    ctrl_guess: tuple[float, ...] | None = None
    rollout_ctrl: tuple[tuple[float, ...], ...] = ()
    max_iter: int = 1000
    tol: float = 1e-6
    ipopt: tuple[tuple[str, Any], ...] = ()
    midpoint_ctrl: str = "auto"
    ctrl_rate_weight: float | None = None
    lower_bound: str = "try"

    def __post_init__(self) -> None:
        pairs = self.ipopt.items() if isinstance(self.ipopt, Mapping) else self.ipopt
        checked = [(str(k), check_ipopt_option(str(k), v, field="ipopt")) for k, v in pairs]
        object.__setattr__(self, "ipopt", tuple(sorted(checked)))
        if self.ctrl_guess is not None:
            object.__setattr__(self, "ctrl_guess", tuple(float(x) for x in self.ctrl_guess))
            for i, x in enumerate(self.ctrl_guess):
                if not math.isfinite(x):
                    raise ValueError(f"ctrl_guess[{i}] must be a finite number (got {x!r})")
        if self.guess == "rollout" and not self.rollout_ctrl:
            raise ValueError(
                "guess 'rollout' needs a control schedule (a scenario's [rollout] ctrl rows)"
            )
        if self.rollout_ctrl:
            object.__setattr__(self, "rollout_ctrl", check_schedule(self.rollout_ctrl))
            if self.guess != "rollout":
                raise ValueError(f"rollout_ctrl needs guess 'rollout' (got guess '{self.guess}')")
        p = self.partitions
        if isinstance(p, bool) or not isinstance(p, int) or not 2 <= p <= MAX_PARTITIONS:
            raise ValueError(f"partitions must be an integer in [2, {MAX_PARTITIONS}] (got {p!r})")
        for name, accepted in (
            ("transcription", TRANSCRIPTIONS),
            ("backend", BACKENDS),
            ("hessian", HESSIANS),
            ("guess", GUESSES),
            ("midpoint_ctrl", MIDPOINT_CTRLS),
            ("lower_bound", LOWER_BOUNDS),
        ):
            value = getattr(self, name)
            if value not in accepted:
                raise ValueError(f"unknown {name} '{value}'; accepted: {', '.join(accepted)}")
        if not isinstance(self.max_iter, int) or not 1 <= self.max_iter <= 100000:
            raise ValueError(f"max_iter must be an integer in [1, 100000] (got {self.max_iter!r})")
        rw = self.ctrl_rate_weight
        if rw is not None and not (
            isinstance(rw, (int, float)) and not isinstance(rw, bool) and math.isfinite(rw)
            and 0 <= rw <= 1e6
        ):  # fmt: skip
            raise ValueError(f"ctrl_rate_weight must be in [0, 1e6] (got {rw!r})")
        tol = self.tol
        if not (isinstance(tol, (int, float)) and math.isfinite(tol) and 1e-14 <= tol <= 1.0):
            raise ValueError(f"tol must be in [1e-14, 1] (got {tol})")

    def midpoint_ctrl_for(self, problem: Problem) -> str:
        """The midpoint controls, "free" or "linear", for problem: midpoint_ctrl unless "auto".

        "auto" is linear where it measured better, free where it did not (one process, 2 cores):
        with linear midpoints the 27 thesis examples all converge and are all realisable (free:
        MTC1b and MTC2b are not, amplifying their plans' discretisation error 34x and 60x), in
        8.8 s of solves against 19.1 s (the centre-of-mass paths in 15-22 iterations instead of
        37-178); the hopper's hop with contact phases took 348 iterations and 68 s against 31
        and 3.9 s, so contact problems keep free midpoints; the thesis mode keeps its
        formulation as published."""
        if self.midpoint_ctrl != "auto":
            return self.midpoint_ctrl
        if problem.contact is not None or problem.mode == "thesis":
            return "free"
        return "linear"

    @property
    def ipopt_options(self) -> dict[str, Any]:
        """The extra IPOPT options as a dict."""
        return dict(self.ipopt)

    def hessian_approximation(self) -> str:
        """IPOPT's hessian_approximation. "auto" is "exact" for both backends. Measured on the
        27 examples, IPOPT's L-BFGS is 2x faster per solve on the power examples but stops at
        1000 iterations on the centre-of-mass-path ones, and starting exact steps from where
        L-BFGS stopped was slower than exact from the start."""
        return "exact" if self.hessian == "auto" else self.hessian

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (ipopt as a table)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["ipopt"] = dict(self.ipopt)
        return out

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> SolveOptions:
        """Inverse of to_dict (unknown keys are ignored: a run of an older version)."""
        known = {f.name for f in fields(SolveOptions)}
        kw = {k: v for k, v in d.items() if k in known}
        kw.setdefault("midpoint_ctrl", "free")  # the formulation of runs from before the option
        kw.setdefault("ctrl_rate_weight", 0.0)  # runs from before the automatic weight
        if kw.get("ctrl_guess") is not None:
            kw["ctrl_guess"] = tuple(kw["ctrl_guess"])
        kw["rollout_ctrl"] = tuple(tuple(r) for r in kw.get("rollout_ctrl", ()))
        return SolveOptions(**kw)


# Command-line flag of `stc-mj solve` for each SolveOptions field (cli.py builds them from this).
FLAGS = {
    "partitions": "--partitions",
    "transcription": "--transcription",
    "backend": "--backend",
    "hessian": "--hessian",
    "guess": "--guess",
    "ctrl_guess": "--ctrl-guess",
    "max_iter": "--max-iter",
    "tol": "--tol",
    "ipopt": "--ipopt",
    "midpoint_ctrl": "--midpoint-ctrl",
    "ctrl_rate_weight": "--ctrl-rate-weight",
    "lower_bound": "--lower-bound",
}


@dataclass(frozen=True)
class Scenario:
    """A problem with the options it is meant to be solved with (a thesis example, a scenario
    file). `solve(scenario)` uses both; `replace` routes each field to the one that has it.
    expect: a scenario file's [expect] table (`stc-mj check`), None without one; it is not part
    of the scenario's equality or hash, which are those of the problem and its options."""

    problem: Problem
    options: SolveOptions = SolveOptions()
    expect: Expectations | None = field(default=None, compare=False)

    def replace(self, **changes: Any) -> Scenario:
        """A copy with fields of the problem or of the options changed, by name."""
        opt_names = {f.name for f in fields(SolveOptions)}
        opt = {k: v for k, v in changes.items() if k in opt_names}
        prob = {k: v for k, v in changes.items() if k not in opt_names}
        return dataclasses.replace(
            self,
            problem=dataclasses.replace(self.problem, **prob) if prob else self.problem,
            options=dataclasses.replace(self.options, **opt) if opt else self.options,
        )

    @property
    def name(self) -> str:
        """The problem's name."""
        return self.problem.name

    @property
    def h(self) -> float:
        """The mesh step, s."""
        return self.problem.duration / self.options.partitions

    def __getattr__(self, name: str) -> Any:
        """Read a field of the problem or of the options by name (scenario.partitions,
        scenario.initial_qpos); a field is in exactly one of the two."""
        if name.startswith("__") or name in ("problem", "options", "expect"):
            raise AttributeError(name)
        for part in (self.problem, self.options):
            if name in {f.name for f in fields(part)}:
                return getattr(part, name)
        raise AttributeError(f"'Scenario' has no field '{name}' in its problem or options")
