"""Resources a solve takes, measured: memory linear in the mesh (the exact Hessian's blocks, not
the Jacobian-of-Jacobian tensor), the same Hessian bits as that tensor gave, a pre-solve memory
estimate that refuses what would not fit, a cached C kernel that does not load rebuilt, contact
pairs in time linear in the pairs, and Ctrl-C at any moment of a solve ending in exit code 130."""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import threading
import time

import casadi as ca
import mujoco
import numpy as np
import pytest

import stc_mj
from stc_mj import Problem, SolveOptions
from stc_mj.dynamics import native
from stc_mj.dynamics.callbacks import _fill, _Jacobian, _points
from stc_mj.dynamics.inverse import MujocoResidual
from stc_mj.model import contact_pairs
from stc_mj.nlp import build_nlp, constraints, memory_estimate
from stc_mj.nlp.checks import physical_memory
from stc_mj.nlp.interrupt import interruptible
from stc_mj.nlp.ipopt import ipopt_options

PYTHON = sys.executable

# Peak memory of one solve in a fresh process (build, IPOPT's set-up, 3 iterations): the
# process image's high-water mark, VmHWM. Not ru_maxrss: Linux carries it over from the parent
# through fork and exec, so a child of a 600 MB test process "peaked" at 624 MB (measured,
# under pytest-xdist) where it takes 310 MB.
PEAK = """
import json, sys
import stc_mj
n, backend = int(sys.argv[1]), sys.argv[2]
sc = stc_mj.get_example("MPA1c", partitions=n, max_iter=3, backend=backend)
sol = stc_mj.solve(sc.replace(lower_bound="off"))  # the NLP as stated: one IPOPT run
with open("/proc/self/status") as f:
    kb = next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
print(json.dumps({"iterations": sol.iterations, "mb": kb / 1024}))
"""


def _clean_environment() -> dict[str, str]:
    """The measuring process's environment: only what the machine needs, nothing that earlier
    tests of this session set (a full-suite run once measured 512 MB where a clean process
    takes 315 MB at 768 partitions)."""
    keep = ("PATH", "HOME", "LANG", "STC_MJ_CACHE", "OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")
    return {k: os.environ[k] for k in keep if k in os.environ}


@functools.cache
def peak_mb(partitions: int, backend: str = "mujoco", **env: str) -> float:
    """Peak resident memory of a fresh process solving MPA1c (3 iterations), MB; measured once
    per test session."""
    run = subprocess.run(
        [PYTHON, "-c", PEAK, str(partitions), backend],
        capture_output=True,
        text=True,
        timeout=600,
        env=_clean_environment() | env,
    )
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["iterations"] == 3
    return out["mb"]


# -- A: the exact Hessian's memory, and its numbers -----------------------------------------
class _OldJacobian(_Jacobian):
    """The Jacobian callback as it was: CasADi differentiated it for the exact Hessian."""

    def has_jacobian(self) -> bool:
        return True

    def has_jac_sparsity(self, oind: int, iind: int) -> bool:
        return True

    def get_jac_sparsity(self, oind: int, iind: int, symmetric: bool) -> ca.Sparsity:
        o = self._owner
        if iind == 0:
            return _old_hessian_sparsity(o.npts, o.nz, o.nv)
        return ca.Sparsity(o.jacobian_sparsity.numel(), o.nv * o.npts)

    def get_jacobian(self, name, inames, onames, opts):
        h = _OldJacobianDerivative(self._owner, opts)
        self._owner._jacobians.append(h)
        return h


def _old_hessian_sparsity(npts: int, nz: int, nv: int) -> ca.Sparsity:
    """d vec(J) / d vec(Z): nv*npts*nz*npts rows (what made memory grow as npts^2)."""
    p, k, i, j = np.meshgrid(
        np.arange(npts), np.arange(nz), np.arange(nz), np.arange(nv), indexing="ij"
    )
    rows = ((p * nz + i) * (nv * npts) + p * nv + j).ravel()
    return ca.Sparsity.triplet(
        nv * npts * nz * npts, nz * npts, rows.tolist(), (p * nz + k).ravel().tolist()
    )


class _OldJacobianDerivative(ca.Callback):
    def __init__(self, owner: MujocoResidual, opts: dict):
        ca.Callback.__init__(self)
        self._owner = owner
        self.construct(owner.name() + "_hess", opts)

    def get_n_in(self) -> int:
        return 3

    def get_n_out(self) -> int:
        return 2

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        o = self._owner
        return [
            ca.Sparsity.dense(o.nz, o.npts),
            ca.Sparsity.dense(o.nv, o.npts),
            o.jacobian_sparsity,
        ][i]

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        o = self._owner
        if i == 0:
            return _old_hessian_sparsity(o.npts, o.nz, o.nv)
        return ca.Sparsity(o.jacobian_sparsity.numel(), o.nv * o.npts)

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg, res) -> int:
        o = self._owner
        z = _points(arg[0], o.nz, o.npts)
        blocks = lambda: np.transpose(o.hessian_blocks(z), (0, 3, 1, 2)).ravel()  # noqa: E731
        return _fill(o.stop, res[0], blocks)


class _OldResidual(MujocoResidual):
    """MujocoResidual with the old second derivatives: no reverse mode of its own, a
    differentiable Jacobian."""

    def has_reverse(self, nadj: int) -> bool:
        return False

    def get_jacobian(self, name, inames, onames, opts):
        jac = _OldJacobian(self, opts)
        self._jacobians.append(jac)
        return jac


def lagrangian_hessians(scenario) -> list[tuple]:
    """IPOPT's Hessian of the Lagrangian (pattern, nonzeros) at three points."""
    nlp = build_nlp(scenario.problem, scenario.options)
    opts = ipopt_options(nlp, verbose=False, warm_started=False)
    solver = ca.nlpsol("stc", "ipopt", {"x": nlp.w, "f": nlp.f, "g": nlp.g}, opts)
    hess = solver.get_function("nlp_hess_l")
    rng = np.random.default_rng(0)
    out = []
    for t in range(3):
        x = nlp.x0 + (0 if t == 0 else rng.normal(0, 0.05, nlp.x0.size))
        h = hess(x, [], 1.0 if t < 2 else 0.3, rng.normal(0, 1, nlp.lbg.size))
        out.append((h.sparsity().get_triplet(), np.array(h.nonzeros())))
    nlp.release()
    return out


@pytest.mark.parametrize("transcription", ["hermite_simpson", "trapezoidal", "thesis_fd"])
def test_exact_hessian_has_the_bits_of_the_jacobian_of_jacobian(monkeypatch, transcription):
    """The block-diagonal Hessian of lambda^T r gives IPOPT the very numbers that CasADi's
    differentiation of the Jacobian gave (same products, summed in the same order), so the
    sweeps' results do not change. thesis_fd's points are combinations of decision variables:
    there two sums run in another order (measured: 1.3e-16 relative at most)."""
    scenario = stc_mj.get_example("MPA1c", transcription=transcription, partitions=6)
    new = lagrangian_hessians(scenario)
    monkeypatch.setattr(constraints, "MujocoResidual", _OldResidual)
    old = lagrangian_hessians(scenario)
    for (sp_new, h_new), (sp_old, h_old) in zip(new, old, strict=True):
        assert sp_new == sp_old
        if transcription == "thesis_fd":
            assert np.abs(h_new - h_old).max() <= 1e-15 * np.abs(h_old).max()
        else:
            assert np.array_equal(h_new, h_old)


def test_exact_hessian_patterns_stay_linear_in_the_points():
    """No pattern CasADi is given has more than O(npts) rows or nonzeros (the old one had
    nv*npts*nz*npts rows: 89 million at 512 partitions)."""
    m = stc_mj.load_model().mj
    npts = 1025
    r = MujocoResidual("r", m, npts, second_order=True)
    z = ca.MX.sym("z", r.nz, npts)
    lam = ca.MX.sym("lam", r.nv, npts)
    hess = ca.Function("h", [z, lam], [ca.hessian(ca.dot(lam, r(z)), z)[0]])
    assert hess.sparsity_out(0).nnz() == npts * r.nz**2  # dense nz x nz blocks
    jacobians = [f for f in r._jacobians if f.n_out() == 3]  # the adjoint's Jacobian
    assert jacobians and all(
        f.sparsity_out(i).size1() <= r.nz * npts for f in jacobians for i in range(3)
    )
    r.release()


@pytest.mark.slow
def test_peak_memory_at_768_partitions_is_linear_not_quadratic():
    """Measured: 0.3 / 0.9 / 3.0 GB at 128 / 256 / 512 partitions before (quadratic), now
    146 / 183 / 247 MB. At 768 partitions (1537 points) the old pattern alone took over 6 GB."""
    assert peak_mb(768) < 500


@pytest.mark.slow
@pytest.mark.parametrize(
    "backend, env",
    [("mujoco", {}), ("mujoco", {"STC_MJ_NATIVE": "0"}), ("symbolic", {})],
    ids=["mujoco-native", "mujoco-python", "symbolic"],
)
def test_4096_partitions_fit_in_one_and_a_half_gigabytes(backend, env):
    """The documented maximum mesh, 3 IPOPT iterations: std::bad_alloc before; measured now
    1.22 GB (native kernel), 1.28 GB (Python loops), 0.89 GB (symbolic)."""
    assert peak_mb(4096, backend, **env) < 1500


# -- B: the memory estimate -------------------------------------------------------------------
def chain_xml(links: int) -> str:
    """A planar chain of `links` hinged capsules, one motor each."""
    body = "".join(
        f'<body name="b{i}" pos="{0 if i == 0 else 0.1} 0 0">'
        f'<joint name="j{i}" axis="0 1 0" damping="0.1"/>'
        '<geom type="capsule" fromto="0 0 0 0.1 0 0" size="0.01" mass="0.1"/>'
        for i in range(links)
    )
    motors = "".join(f'<motor joint="j{i}"/>' for i in range(links))
    return (
        f"<mujoco><worldbody>{body}{'</body>' * links}</worldbody>"
        f"<actuator>{motors}</actuator></mujoco>"
    )


def chain_problem(links: int) -> Problem:
    n = links
    return Problem(
        model=chain_xml(n),
        duration=1.0,
        initial_qpos=[0.0] * n,
        final_qpos=[0.3] * n,
        ctrl_lower=[-10.0] * n,
        ctrl_upper=[10.0] * n,
        floor=False,
    )


@pytest.mark.slow
def test_memory_estimate_is_near_the_measured_peak():
    """The estimate against the peak (VmHWM) of a real solve (lamp, 768 partitions: ~310 MB against
    411 MB estimated; at 4096, 1.22 GB against 1.54 GB)."""
    scenario = stc_mj.get_example("MPA1c", partitions=768)
    estimate = memory_estimate(scenario.problem, scenario.options) / 1e6
    assert 0.5 < peak_mb(768) / estimate < 1.2


def test_a_solve_that_would_not_fit_is_refused_before_it_starts():
    """A 40-link chain (160 variables per point) at 4096 partitions: about 0.5 TB by the
    estimate. One line naming the partitions, the estimate and this machine's memory, in well
    under the time the build alone would take."""
    total = physical_memory()
    assert total is not None
    problem = chain_problem(40)
    options = SolveOptions(partitions=4096)
    need = memory_estimate(problem, options)
    assert need > total  # true of any machine with less than ~500 GB
    start = time.perf_counter()
    with pytest.raises(ValueError) as info:
        stc_mj.solve(problem, options)
    assert time.perf_counter() - start < 5
    message = str(info.value)
    assert "\n" not in message
    assert "partitions = 4096" in message
    assert f"{need / 1e9:.3g} GB" in message and f"{total / 1e9:.3g} GB" in message
    # The same chain on a coarse mesh fits and is not refused.
    assert memory_estimate(problem, SolveOptions(partitions=8)) < total


# -- C: a cached kernel that does not load --------------------------------------------------
def test_an_empty_cached_kernel_is_rebuilt(monkeypatch, tmp_path):
    """A 0-byte file where the kernel is cached (a full disk, a killed compiler) used to fail
    to load in every process after it, each falling back to the Python loops for good."""
    if native.load() is None:
        pytest.skip(f"native kernel unavailable: {native.reason()}")
    monkeypatch.setenv("STC_MJ_CACHE", str(tmp_path / "first"))
    lib, why = native._build()
    assert lib is not None and why == ""
    [built] = (tmp_path / "first" / "native").iterdir()
    broken = tmp_path / "second" / "native" / built.name
    broken.parent.mkdir(parents=True)
    broken.write_bytes(b"")
    monkeypatch.setenv("STC_MJ_CACHE", str(tmp_path / "second"))
    lib, why = native._build()
    assert why == "" and lib is not None
    assert broken.stat().st_size == built.stat().st_size > 0
    assert [p.name for p in broken.parent.iterdir()] == [built.name]  # no temporary left
    assert native.cached_kernel() == broken


# -- D: contact pairs --------------------------------------------------------------------------
def contact_pairs_reference(m: mujoco.MjModel) -> list[tuple[str, str]]:
    """The former O(ngeom^2) loop, kept as the reference."""
    off = int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    if m.opt.disableflags & off:
        return []
    name = lambda g: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"  # noqa: E731
    root = lambda b: int(m.body_weldid[b])  # noqa: E731
    pairs = [(name(m.pair_geom1[i]), name(m.pair_geom2[i])) for i in range(m.npair)]
    filter_parent = not m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    for g1 in range(m.ngeom):
        for g2 in range(g1 + 1, m.ngeom):
            b1, b2 = root(m.geom_bodyid[g1]), root(m.geom_bodyid[g2])
            if b1 == b2:
                continue
            if not (m.geom_contype[g1] & m.geom_conaffinity[g2]) and not (
                m.geom_contype[g2] & m.geom_conaffinity[g1]
            ):
                continue
            if filter_parent and b1 != 0 and b2 != 0:
                if root(m.body_parentid[b1]) == b2 or root(m.body_parentid[b2]) == b1:
                    continue
            pairs.append((name(g1), name(g2)))
    return pairs


def random_model(rng: np.random.Generator) -> mujoco.MjModel:
    """A random tree of bodies (some welded: no joint), geoms with random contype/conaffinity
    bits (some nameless), explicit pairs, and now and then contacts, constraints or the parent
    filter disabled."""
    spec = mujoco.MjSpec()
    flags = 0
    for bit, p in [
        ("mjDSBL_FILTERPARENT", 0.3),
        ("mjDSBL_CONTACT", 0.1),
        ("mjDSBL_CONSTRAINT", 0.1),
    ]:
        if rng.random() < p:
            flags |= int(getattr(mujoco.mjtDisableBit, bit))
    spec.option.disableflags = flags
    bodies = [spec.worldbody]
    geoms = []

    def add_geoms(body, count):
        for _ in range(count):
            g = body.add_geom()
            g.type = mujoco.mjtGeom.mjGEOM_SPHERE
            g.size = [0.05, 0, 0]
            g.contype = int(rng.integers(0, 4))
            g.conaffinity = int(rng.integers(0, 4))
            if rng.random() < 0.8:
                g.name = f"g{len(geoms)}"
            geoms.append(g)

    add_geoms(spec.worldbody, int(rng.integers(0, 4)))
    for i in range(int(rng.integers(1, 9))):
        parent = bodies[int(rng.integers(0, len(bodies)))]
        body = parent.add_body(name=f"b{i}", pos=[0.1, 0, 0], mass=0.1)
        body.inertia, body.explicitinertial = [1e-3] * 3, True  # geoms or not
        if rng.random() < 0.7:  # else welded to its parent
            body.add_joint(type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
        add_geoms(body, int(rng.integers(0, 4)))
        bodies.append(body)
    named = [g.name for g in geoms if g.name]
    for k in range(int(rng.integers(0, 3)) if len(named) >= 2 else 0):
        a, b = rng.choice(len(named), 2, replace=False)
        spec.add_pair(name=f"p{k}", geomname1=named[a], geomname2=named[b])
    return spec.compile()


def test_contact_pairs_equal_the_former_loop_on_random_models():
    rng = np.random.default_rng(5)
    seen = 0
    for _ in range(300):
        m = random_model(rng)
        expected = contact_pairs_reference(m)
        assert contact_pairs(m) == expected
        seen += bool(expected)
    assert seen > 100  # most models have pairs: the comparison is not vacuous


def three_thousand_geoms() -> mujoco.MjModel:
    """2000 terrain geoms on the world body, which meet only a foot; a 100-body tree (parent
    of body b: body b // 2 - 1, the world for the first two) with one collision geom per body
    and 9 visual ones (contype 4, conaffinity 0: they meet nothing); body 99's second is the
    foot."""
    spec = mujoco.MjSpec()
    for i in range(2000):
        g = spec.worldbody.add_geom(name=f"t{i}", pos=[i * 0.1, 0, 0], size=[0.05, 0, 0])
        g.contype, g.conaffinity = 8, 8
    bodies = [spec.worldbody]
    for b in range(100):
        body = bodies[b // 2].add_body(name=f"b{b}", pos=[0.1, 0, 1])
        body.add_joint(type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
        for k in range(10):
            g = body.add_geom(name=f"b{b}g{k}", size=[0.05, 0, 0])
            g.contype, g.conaffinity = (1, 1) if k == 0 else (4, 0)
            if (b, k) == (99, 1):
                g.contype, g.conaffinity = 0, 8
        bodies.append(body)
    return spec.compile()


def test_contact_pairs_of_3000_geoms_take_well_under_a_second():
    """4.5 million geom pairs to consider; the former loop took 4.9 s here (12,000 geoms:
    52 s)."""
    m = three_thousand_geoms()
    assert m.ngeom == 3000
    start = time.perf_counter()
    pairs = contact_pairs(m)
    assert time.perf_counter() - start < 0.3
    # The collision geoms of every two bodies but the 98 parent-child ones, and the foot with
    # every terrain geom, in ascending geom order (the terrain's come first).
    assert len(pairs) == 100 * 99 // 2 - 98 + 2000
    assert pairs[0] == ("t0", "b99g1") and pairs[1999] == ("t1999", "b99g1")
    assert ("b0g0", "b1g0") in pairs and ("b0g0", "b2g0") not in pairs  # b0 is b2's parent


# -- E: Ctrl-C at any moment --------------------------------------------------------------------
def test_a_process_that_ignores_sigint_keeps_ignoring_it_during_a_solve():
    """A sweep's pool worker ignores Ctrl-C (its parent's to handle): a solve does not take it."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with interruptible(threading.Event()):
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)
    with interruptible(threading.Event()):
        assert signal.getsignal(signal.SIGINT) is not previous  # held during a solve
    assert signal.getsignal(signal.SIGINT) is previous


class _SignalsItself(ca.Callback):
    """A CasADi function whose Python body sends this process a signal: the handler then runs
    beneath CasADi's C++, as it did when a sweep's worker was stopped during a solve."""

    def __init__(self, sig: signal.Signals):
        ca.Callback.__init__(self)
        self.sig, self.returned = sig, False
        self.construct("signals_itself", {})

    def eval(self, arg):
        os.kill(os.getpid(), self.sig)
        for _ in range(1000):  # the handler runs between these bytecodes
            pass
        self.returned = True
        return [arg[0] * 2]


class _Stopped(BaseException):
    """What a program's own SIGTERM handler raises (a pool worker's _Terminated)."""


@pytest.mark.parametrize("sigint", ["handled", "ignored"])
def test_a_sigterm_inside_a_casadi_callback_reaches_the_programs_handler_after_the_solve(sigint):
    """A pool worker (SIGINT ignored, SIGTERM raising its own exception) stopped while CasADi ran
    Python: raised there, the exception became CasADi's error and a traceback on stderr (seen
    in CI: a sweep interrupted by Ctrl-C). Held, CasADi's call returns normally, and leaving
    the solve hands the signal to the program's handler, once."""
    calls = []

    def on_term(signum, frame):
        calls.append(signum)
        raise _Stopped

    previous = signal.signal(signal.SIGTERM, on_term)
    previous_int = signal.signal(
        signal.SIGINT, signal.SIG_IGN if sigint == "ignored" else signal.default_int_handler
    )
    try:
        f = _SignalsItself(signal.SIGTERM)
        stop = threading.Event()
        with pytest.raises(_Stopped):
            with interruptible(stop):
                assert float(f(3.0)) == 6.0  # CasADi's call was not cut short
        assert f.returned and stop.is_set() and calls == [signal.SIGTERM]
        assert signal.getsignal(signal.SIGTERM) is on_term  # restored
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)


@pytest.mark.slow
def test_sigint_at_any_moment_of_a_solve_exits_130_and_writes_nothing(tmp_path):
    """`python -m stc_mj.cli solve` hit by SIGINT 0.05..0.6 s after its imports are done (the
    scenario, the NLP's build, CasADi's construction of IPOPT's functions, IPOPT, the
    validation): every time exit code 130, one line on stderr, no run folder. Before, an
    interrupt during CasADi's construction gave a RuntimeError traceback, or was swallowed and
    the result written. (An interrupt during Python's own imports, before stc_mj's code runs,
    is the interpreter's: its timing is taken from `-X importtime`.)"""
    for i, delay in enumerate([0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6]):
        out = tmp_path / f"run{i}"
        p = subprocess.Popen(
            [PYTHON, "-X", "importtime", "-m", "stc_mj.cli", "solve", "--example", "MPA1c"]
            + ["--out", str(out)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=tmp_path,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        assert p.stderr is not None
        for line in p.stderr:  # importtime reports a module once it is imported
            if line.rstrip().endswith("| stc_mj.cli"):
                break
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=120)
        said = [line for line in err.splitlines() if not line.startswith("import time:")]
        assert p.returncode == 130, (delay, err)
        assert said == ["stc-mj: interrupted; no result was written"], (delay, said)
        assert not out.exists(), delay
