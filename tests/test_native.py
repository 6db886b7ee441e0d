"""The C kernel (stc_mj/dynamics/native.py, dynamics/native/inverse.c) against the Python
reference loops of stc_mj.dynamics.inverse: same numbers, any thread count, the fallbacks, and a
whole solve."""

from __future__ import annotations

import threading

import casadi as ca
import mujoco
import numpy as np
import pytest

from stc_mj import example_problem, solve
from stc_mj.dynamics import native
from stc_mj.dynamics.inverse import (
    FD_EPS,
    HESSIAN_STEP,
    MujocoResidual,
    derivative_model,
    residual_hessian_blocks,
    residual_jacobian_blocks,
    residuals,
    second_order_variables,
)
from stc_mj.model import load_model

# Uneven thread ranges for the Jacobian and Hessian blocks: 18 + 19 points with 2 threads,
# 12 + 12 + 13 with 3 (residuals stay on one thread below 512 points: min_points in inverse.c).
NPTS = 37

# A cart on a rail (slide) with a hinged pendulum: a motor on each joint, or none (nu = 0).
CART = """
<mujoco>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="cart">
      <joint name="x" type="slide" axis="1 0 0" damping="0.3"/>
      <geom type="box" size="0.2 0.1 0.05" mass="1"/>
      <body name="pole">
        <joint name="theta" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.6" size="0.02" mass="0.3"/>
      </body>
    </body>
  </worldbody>
  {actuators}
</mujoco>
"""
MOTORS = '<actuator><motor joint="x" gear="2"/><motor joint="theta"/></actuator>'


def lamp_model() -> mujoco.MjModel:
    return derivative_model(load_model().mj)


def cart_model(actuated: bool) -> mujoco.MjModel:
    xml = CART.format(actuators=MOTORS if actuated else "")
    return derivative_model(mujoco.MjModel.from_xml_string(xml))


def random_points(m: mujoco.MjModel, npts: int = NPTS, seed: int = 3) -> np.ndarray:
    """z (nz, npts) = [q; v; a; ctrl] at random states."""
    rng = np.random.default_rng(seed)
    return np.vstack(
        [
            rng.uniform(-2, 2, (m.nq, npts)),
            rng.normal(0, 2, (m.nv, npts)),
            rng.normal(0, 10, (m.nv, npts)),
            rng.uniform(0, 10, (m.nu, npts)),
        ]
    )


@pytest.fixture(scope="module", autouse=True)
def compiled() -> None:
    if native.load() is None:
        pytest.skip(f"native kernel unavailable: {native.reason()}")


def reference(m: mujoco.MjModel, z: np.ndarray, vary: np.ndarray):
    d = mujoco.MjData(m)
    return (
        residuals(m, d, z),
        residual_jacobian_blocks(m, d, z),
        residual_hessian_blocks(m, d, z, vary),
    )


def computed(m: mujoco.MjModel, z: np.ndarray, vary: np.ndarray, threads: int):
    k, how = native.kernel(m, threads)
    assert k is not None, how
    return (
        k.residuals(z),
        k.jacobian_blocks(z, FD_EPS),
        k.hessian_blocks(z, vary, FD_EPS, HESSIAN_STEP),
    )


@pytest.mark.parametrize("which", ["lamp", "cart", "cart_nu0"])
def test_kernel_repeats_the_python_reference(which: str) -> None:
    """The C code makes the same MuJoCo calls on the same inputs and the same floating-point
    operations in the same order (steps, differences, divisions; FMA contraction off), so the
    results agree to rounding at worst: 1e-12 of each output's largest entry (in practice they
    are bit-identical). 1, 2 and 3 threads only split the points, so they are identical."""
    m = {
        "lamp": lamp_model,
        "cart": lambda: cart_model(True),
        "cart_nu0": lambda: cart_model(False),
    }[which]()
    vary = second_order_variables(m, mujoco.MjData(m))
    assert vary.size > 0
    z = random_points(m)
    ref = reference(m, z, vary)
    one = computed(m, z, vary, threads=1)
    for r, c in zip(ref, one, strict=True):
        assert c.shape == r.shape
        np.testing.assert_allclose(c, r, rtol=0, atol=1e-12 * np.abs(r).max())
    for threads in (2, 3):
        for a, b in zip(one, computed(m, z, vary, threads), strict=True):
            np.testing.assert_array_equal(a, b)


def test_residuals_split_over_threads() -> None:
    """Enough points (601) that the residuals run on several threads: same as the reference."""
    m = lamp_model()
    z = random_points(m, npts=601)
    ref = residuals(m, mujoco.MjData(m), z)
    for threads in (1, 2, 3):
        k, _ = native.kernel(m, threads)
        np.testing.assert_allclose(k.residuals(z), ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_velocity_probes_without_dfda_drop_only_rounding_noise() -> None:
    """Skipping d/da on the velocity probes changes only d^2 r / da dv (and its mirror), zero
    for the lamp. The reference holds rounding noise there: ~1e-16 |qfrc| / FD_EPS in each
    forward difference, divided by 2 HESSIAN_STEP, ~1e-6 |qfrc|; bounded by 1e-5 of the
    Hessian's largest entry (measured 2e-6)."""
    m = lamp_model()
    vary = second_order_variables(m, mujoco.MjData(m))
    z = random_points(m)
    ref = reference(m, z, vary)[2]
    k, _ = native.kernel(m, 2)
    h = k.hessian_blocks(z, vary, FD_EPS, HESSIAN_STEP, skip_dfda_v=True)
    nq, nv = m.nq, m.nv
    a, v = slice(nq + nv, nq + 2 * nv), slice(nq, nq + nv)
    cross = np.zeros(h.shape, bool)
    cross[:, a, :, v] = True
    cross[:, v, :, a] = True
    np.testing.assert_array_equal(h[~cross], ref[~cross])
    assert np.all(h[cross] == 0)
    assert np.abs(ref[cross]).max() < 1e-5 * np.abs(ref).max()


def test_residual_reports_its_implementation(monkeypatch: pytest.MonkeyPatch) -> None:
    m = load_model().mj
    monkeypatch.setenv("STC_MJ_THREADS", "2")
    assert MujocoResidual("r", m, 4).implementation == "native, 2 threads"
    monkeypatch.setenv("STC_MJ_THREADS", "1")
    assert MujocoResidual("r", m, 4).implementation == "native, 1 thread"
    monkeypatch.setenv("STC_MJ_NATIVE", "0")
    f = MujocoResidual("r", m, 4)
    assert f.implementation == "python: STC_MJ_NATIVE=0" and f.native is None


@pytest.mark.parametrize("value", ["0", "-1", "two", "1.5"])
def test_bad_thread_count_is_refused(monkeypatch: pytest.MonkeyPatch, value: str) -> None:
    monkeypatch.setenv("STC_MJ_THREADS", value)
    with pytest.raises(ValueError, match="STC_MJ_THREADS.*integer >= 1"):
        native.threads()


def test_unsupported_model_falls_back() -> None:
    m = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>'
    )
    k, how = native.kernel(derivative_model(m))
    assert k is None and how == "python: nq != nv (ball or free joints)"


def test_build_reasons(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    monkeypatch.setenv("STC_MJ_CACHE", str(tmp_path))
    monkeypatch.setattr(native.shutil, "which", lambda name: None)
    assert native._build() == (None, "no C compiler (cc or gcc) on PATH")
    monkeypatch.undo()
    bad = tmp_path / "bad.c"
    bad.write_text("this is not C;\n")
    monkeypatch.setenv("STC_MJ_CACHE", str(tmp_path))
    monkeypatch.setattr(native, "SOURCE", bad)
    lib, why = native._build()
    assert lib is None and why.startswith("compilation failed: ")
    assert not list((tmp_path / "native").iterdir())  # no temporary left behind


def test_concurrent_builds_share_one_file(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    """Two builders at once (as in a process pool): both load, one cached file, no leftovers."""
    monkeypatch.setenv("STC_MJ_CACHE", str(tmp_path))
    results: list = []
    builders = [threading.Thread(target=lambda: results.append(native._build())) for _ in "ab"]
    for b in builders:
        b.start()
    for b in builders:
        b.join()
    assert [why for _, why in results] == ["", ""]
    assert [p.suffix for p in (tmp_path / "native").iterdir()] == [".so"]


def test_solve_is_the_same_with_either_implementation(monkeypatch: pytest.MonkeyPatch) -> None:
    """MPA1a with exact Hessians: the same residuals and derivatives give IPOPT the same steps
    (the objectives agree far below rel 1e-8; they are equal when the numbers are)."""
    fast = solve(example_problem("MPA1a"))
    monkeypatch.setenv("STC_MJ_NATIVE", "0")
    slow = solve(example_problem("MPA1a"))
    assert fast.status == slow.status == "converged"
    assert fast.iterations == slow.iterations
    assert fast.objective == pytest.approx(slow.objective, rel=1e-8)


@pytest.mark.parametrize("mixed_from_q", [True, False])
def test_fd_hessian_blocks_match_exact_second_derivatives(model, sym, mixed_from_q):
    """Both ways of differencing agree with the symbolic Lagrangian's exact second derivatives.

    Central differences (step 1e-4) of mjd_inverseFD's forward-difference Jacobians: the notes
    measured ~1e-5 relative; 2e-4 of the largest entry leaves room and still catches a wrong
    index or a missing symmetry fill (those are O(1) errors).
    """
    md = derivative_model(model)
    d = mujoco.MjData(md)
    rng = np.random.default_rng(11)
    npts = 5
    z = np.vstack(
        [
            rng.uniform(-1, 1, (md.nq, npts)),
            rng.normal(0, 2, (md.nv, npts)),
            rng.normal(0, 5, (md.nv, npts)),
            rng.uniform(0, 50, (md.nu, npts)),
        ]
    )
    vary = second_order_variables(md, d)
    fd = residual_hessian_blocks(md, d, z, vary, mixed_from_q=mixed_from_q)
    zs = ca.SX.sym("z", z.shape[0])
    r = sym.residual(zs)
    exact_fn = ca.Function(
        "h", [zs], [ca.vertcat(*[ca.hessian(r[j], zs)[0] for j in range(md.nv)])]
    )
    for p in range(npts):
        h = np.array(exact_fn(z[:, p])).reshape(md.nv, z.shape[0], z.shape[0])  # (j, i, k)
        exact = np.transpose(h, (1, 0, 2))  # (i, j, k) as the blocks
        scale = np.abs(exact).max()
        assert np.abs(fd[p] - exact).max() < 2e-4 * scale
