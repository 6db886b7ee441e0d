"""The MuJoCo model as stc_mj uses it: resolved once into a frozen, hashable `Model` handle.

`load_model` accepts an MJCF path, an MJCF string, a compiled `mujoco.MjModel` or a
`mujoco.MjSpec` and compiles it once. The handle keeps the model's exact binary (MuJoCo's MJB,
which holds meshes and other assets) and its MJCF text (includes and assets resolved, from
`MjSpec.to_xml`), so a run folder can carry its own copy of the model and be judged, plotted and
played anywhere; everything else (names, coordinates, kinematics, actuator descriptions,
contact pairs, notes) is derived from the compiled model on first use and kept.

Two compiled views exist: `written` is the model as its file says; `mj` is the model as stc_mj
optimises and replays it, with contacts disabled (trajectories are contact-free; a floor is a
constraint on the sites' heights). Neither may be mutated: copy first (`copy.copy(model.mj)`).
"""

from __future__ import annotations

import copy
import functools
import hashlib
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from .contacts import contact_pairs

if TYPE_CHECKING:
    from .dynamics.kinematics import Kinematics
    from .units import Coordinates

LAMP_SOURCE = "stc_mj:luxo.xml"  # source of the packaged thesis lamp
PLANAR_CHAIN, GENERIC = "planar_chain", "generic"  # Model.kind


def lamp_model_path() -> Path:
    """Path of the packaged thesis lamp MJCF (identical to models/luxo.xml in the repository)."""
    return Path(str(resources.files("stc_mj") / "data" / "luxo.xml"))


@dataclass(frozen=True, eq=False)
class Model:
    """A compiled MuJoCo model with everything stc_mj reads from it, resolved once.

    Attributes:
        mjb: the model's exact binary (`mujoco.mj_saveModel`); it recompiles bit-identically.
        xml: its MJCF text with includes and assets resolved ("" if MuJoCo cannot write it,
            e.g. a model given as a compiled MjModel); readable, portable, not bit-exact.
        source: where it came from (a file path, "<xml>", "<MjModel>", "<MjSpec>", a run
            folder's model.mjb, or LAMP_SOURCE).

    Equal and hashed by the SHA-256 of `mjb`: two handles of the same compiled model are equal.
    """

    mjb: bytes = field(repr=False)
    xml: str = field(repr=False)
    source: str

    # -- identity -------------------------------------------------------------------------
    @cached_property
    def digest(self) -> str:
        """SHA-256 of the exact binary, hex."""
        return hashlib.sha256(self.mjb).hexdigest()

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Model) and other.digest == self.digest

    def __hash__(self) -> int:
        return hash(self.digest)

    def __repr__(self) -> str:
        m = self.written
        return (
            f"Model({self.source!r}, nq={m.nq}, nv={m.nv}, nu={m.nu}, kind={self.kind!r}, "
            f"sha256={self.digest[:12]})"
        )

    # -- compiled views -------------------------------------------------------------------
    @cached_property
    def written(self) -> mujoco.MjModel:
        """The model as written (contacts as the file sets them). Do not mutate."""
        return mujoco.MjModel.from_binary_path("model.mjb", {"model.mjb": self.mjb})

    @cached_property
    def mj(self) -> mujoco.MjModel:
        """The model as stc_mj optimises and replays it: contacts disabled. Do not mutate."""
        m = copy.copy(self.written)
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        return m

    # -- names and structure --------------------------------------------------------------
    @cached_property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in joint order (a nameless joint is '#i')."""
        return joint_names(self.written)

    @cached_property
    def actuator_names(self) -> tuple[str, ...]:
        """Actuator names in ctrl order (a nameless actuator is '#i')."""
        return actuator_names(self.written)

    @cached_property
    def site_names(self) -> tuple[str, ...]:
        """Site names in site order."""
        return names(self.written, mujoco.mjtObj.mjOBJ_SITE, self.written.nsite)

    @cached_property
    def kind(self) -> str:
        """PLANAR_CHAIN (a lamp-like chain in the x-z plane: thesis coordinates, absolute
        angles, a floor by default) or GENERIC (any other hinge/slide model). The one answer
        to "is this like the lamp?"."""
        from .dynamics.kinematics import is_planar_chain

        return PLANAR_CHAIN if is_planar_chain(self.mj) else GENERIC

    @property
    def is_planar_chain(self) -> bool:
        """`kind == PLANAR_CHAIN`."""
        return self.kind == PLANAR_CHAIN

    @cached_property
    def coordinates(self) -> Coordinates:
        """The coordinates a person reads (thesis coordinates for a planar chain)."""
        from .units import coordinates

        return coordinates(self.mj)

    @cached_property
    def kinematics(self) -> Kinematics:
        """Forward kinematics and actuator models in CasADi symbols (built once)."""
        from .dynamics.kinematics import kinematics

        return kinematics(self.mj)

    @cached_property
    def stiffness_per_ctrl(self) -> np.ndarray:
        """(nu,) joint stiffness per unit ctrl; see `stiffness_per_ctrl`. Read-only."""
        k = stiffness_per_ctrl(self.written)
        k.setflags(write=False)
        return k

    @cached_property
    def controls_are_stiffness(self) -> bool:
        """Every control is a spring's stiffness (the lamp, a [figure]): the modes' stiffness
        bounds, the k labels of table.csv, plots and viewer, and N.m/rad apply. The one
        predicate for it."""
        return controls_are_stiffness(self.written)

    @cached_property
    def ctrl_units(self) -> tuple[str, ...]:
        """What one unit of each control is (see `ctrl_unit`), in ctrl order."""
        return tuple(ctrl_unit(self.written, j) for j in range(self.written.nu))

    @cached_property
    def contact_pairs(self) -> tuple[tuple[str, str], ...]:
        """Geom pairs that could touch in the model as written (see `contact_pairs`)."""
        return tuple(contact_pairs(self.written))

    @cached_property
    def notes(self) -> tuple[str, ...]:
        """What stc_mj does to the model as written, in words (empty for the packaged lamp)."""
        return tuple(model_notes(self))

    def min_effective_inertia(self, dofs: tuple[int, ...]) -> np.ndarray:
        """Smallest 1/(M^-1)_jj over poses for each dof (kg.m^2 or kg), computed once per
        dofs (see nlp.resolution.min_effective_inertia)."""
        cache = self.__dict__.setdefault("_min_inertia", {})
        if dofs not in cache:
            from .nlp.resolution import min_effective_inertia

            cache[dofs] = min_effective_inertia(self.mj, list(dofs))
        return cache[dofs]


# -- loading ------------------------------------------------------------------------------
def _binary(m: mujoco.MjModel) -> bytes:
    buf = np.zeros(mujoco.mj_sizeModel(m), np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    return buf.tobytes()


def _spec_xml(spec: mujoco.MjSpec) -> str:
    """MuJoCo's own MJCF writer; "" when it cannot write this model."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # deprecated compiler attributes are re-read only
            return spec.to_xml()
    except Exception:  # MuJoCo raises plain exceptions for unwritable models
        return ""


def _compile_error(what: str, exc: Exception) -> ValueError:
    text = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    return ValueError(f"model {what} does not compile: {text or 'unknown error'}")


def _from_file(path: Path, source: str) -> Model:
    if not path.is_file():
        raise FileNotFoundError(f"model file not found: {path}")
    binary = path.suffix == ".mjb"  # MuJoCo's compiled binary: no MJCF text to keep
    try:
        if binary:
            m = mujoco.MjModel.from_binary_path(str(path))
        else:
            m = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise _compile_error(str(path), exc) from None
    if binary:
        return Model(_binary(m), "", source)
    try:
        xml = _spec_xml(mujoco.MjSpec.from_file(str(path)))
    except Exception:
        xml = ""
    return Model(_binary(m), xml, source)


@functools.cache
def lamp() -> Model:
    """The packaged thesis lamp (an immutable handle, loaded once per process)."""
    return _from_file(lamp_model_path(), LAMP_SOURCE)


def load_model(
    source: str | Path | mujoco.MjModel | mujoco.MjSpec | Model | None = None,
    *,
    assets: dict[str, bytes] | None = None,
) -> Model:
    """Resolve a model once into a `Model` handle.

    Args:
        source: None (the packaged lamp); a path to an MJCF (.xml) or MJB (.mjb) file; an MJCF
            string (text starting with "<"); a compiled MjModel; an MjSpec (compiled here); or
            a Model (returned as is).
        assets: file name -> bytes for an MJCF string that references meshes or textures.

    Raises:
        FileNotFoundError: no such file. ValueError: the model does not compile.
    """
    if source is None:
        return lamp()
    if isinstance(source, Model):
        return source
    if isinstance(source, mujoco.MjModel):
        return Model(_binary(source), "", "<MjModel>")
    if isinstance(source, mujoco.MjSpec):
        spec: Any = source  # mujoco is typed Any (typings/mujoco): isinstance cannot narrow
        try:
            m = spec.compile()
        except ValueError as exc:
            raise _compile_error("<MjSpec>", exc) from None
        return Model(_binary(m), _spec_xml(spec), "<MjSpec>")
    if isinstance(source, str) and source.lstrip().startswith("<"):
        try:
            m = mujoco.MjModel.from_xml_string(source, assets or {})
            xml = _spec_xml(mujoco.MjSpec.from_string(source, assets=assets or {}))
        except ValueError as exc:
            raise _compile_error("<xml>", exc) from None
        return Model(_binary(m), xml or source, "<xml>")
    path = Path(source)
    if path == lamp_model_path():
        return lamp()
    return _from_file(path, str(path))


def compile_model(source: str | Path | Model | None = None) -> mujoco.MjModel:
    """The model as written (contacts as its file says): `load_model(source).written`."""
    return load_model(source).written


# -- descriptions -------------------------------------------------------------------------
def model_notes(model: Model) -> list[str]:
    """What stc_mj does to the model as written, in words (empty for the packaged lamp)."""
    m = model.written
    notes = []
    pairs = contact_pairs(m)
    if pairs:
        shown = ", ".join(f"{a}/{b}" for a, b in pairs[:4]) + (" ..." if len(pairs) > 4 else "")
        notes.append(
            f"contacts off: {len(pairs)} geom pair(s) of the model could touch ({shown}); a "
            "motion is contact-free (MuJoCo's contacts disabled) unless its scenario gives "
            "[contact] sites and [[phases]], whose forces the plan carries and whose replay has "
            "contacts on"
        )
    if m.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_INVDISCRETE):
        notes.append(
            "the model enables invdiscrete: stc_mj's residuals clear it (the collocation "
            "enforces the continuous-time equations of motion)"
        )
    if model.source == LAMP_SOURCE:
        return notes
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        notes.append(
            "the model integrates with RK4: derivatives use a copy with the Euler "
            "integrator (inverse dynamics do not depend on it); the replay uses RK4"
        )
    else:
        name = mujoco.mjtIntegrator(m.opt.integrator).name.removeprefix("mjINT_")
        notes.append(
            f"the model integrates with {name}; the replay uses RK4, a 4th-order judge of the "
            "same continuous dynamics (--replay-integrator model for the model's own)"
        )
    return notes


def stiffness_per_ctrl(m: mujoco.MjModel) -> np.ndarray:
    """(nu,) joint stiffness per unit ctrl (N.m/rad or N/m): -gear^2 * gainprm[1] for a joint
    actuator with affine gain whose force falls with its length (the lamp's variable-stiffness
    springs, force = ctrl * (rest - angle)); 0 for every other actuator."""
    joint = m.actuator_trntype == int(mujoco.mjtTrn.mjTRN_JOINT)
    affine = m.actuator_gaintype == int(mujoco.mjtGain.mjGAIN_AFFINE)
    k = -(m.actuator_gear[:, 0] ** 2) * m.actuator_gainprm[:, 1]
    return np.where(joint & affine & (k > 0), k, 0.0)


def ctrl_unit(model: mujoco.MjModel, j: int) -> str:
    """What one unit of actuator j's ctrl is at its joint: 'N.m' for a motor of gear 1 on a
    hinge, '1 = 200 N.m' for gear 200, 'N' on a slide; 'N.m/rad' for a spring's stiffness;
    'actuator input' for any other actuator (a position servo, a muscle, activation dynamics)."""
    if stiffness_per_ctrl(model)[j] > 0:
        return "N.m/rad"
    affine = (
        model.actuator_dyntype[j] == mujoco.mjtDyn.mjDYN_NONE
        and model.actuator_gaintype[j] == mujoco.mjtGain.mjGAIN_FIXED
        and model.actuator_biastype[j] == mujoco.mjtBias.mjBIAS_NONE
    )
    if not affine or model.actuator_trntype[j] != mujoco.mjtTrn.mjTRN_JOINT:
        return "actuator input"
    joint = model.actuator_trnid[j, 0]
    unit = "N" if model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_SLIDE else "N.m"
    scale = float(model.actuator_gainprm[j, 0] * model.actuator_gear[j, 0])
    return unit if scale == 1.0 else f"1 = {scale:.4g} {unit}"


def controls_are_stiffness(m: mujoco.MjModel) -> bool:
    """Every control is a spring's stiffness (see `Model.controls_are_stiffness`)."""
    return m.nu > 0 and bool(np.all(stiffness_per_ctrl(m) > 0))


def limited_joints(m: mujoco.MjModel) -> list[int]:
    """The joints whose range bounds one qpos entry of their own: limited hinges (rad) and
    slides (m), in joint order (a ball joint's range is a cone about its quaternion)."""
    kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    return [j for j in range(m.njnt) if m.jnt_limited[j] and int(m.jnt_type[j]) in kinds]


def is_hinge(m: mujoco.MjModel, j: int) -> bool:
    """Joint j is a hinge: its coordinate is an angle (rad; people read degrees)."""
    return int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE)


def inverse_mass_diagonal(m: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """(M^-1)_jj from MuJoCo's inertia at every pose qpos (n, nq); (n, nv), 1/kg or 1/(kg.m^2)."""
    d = mujoco.MjData(m)
    out = np.empty((qpos.shape[0], m.nv))
    full = np.empty((m.nv, m.nv))
    for i, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_crb(m, d)
        mujoco.mj_fullM(m, d, full)
        out[i] = np.diag(np.linalg.inv(full))
    return out


def names(m: mujoco.MjModel, obj: mujoco.mjtObj, count: int) -> tuple[str, ...]:
    """Names of `count` objects of type obj ('#i' for a nameless one)."""
    return tuple(mujoco.mj_id2name(m, obj, i) or f"#{i}" for i in range(count))


def joint_names(m: mujoco.MjModel) -> tuple[str, ...]:
    """Joint names in joint order."""
    return names(m, mujoco.mjtObj.mjOBJ_JOINT, m.njnt)


def actuator_names(m: mujoco.MjModel) -> tuple[str, ...]:
    """Actuator names in ctrl order."""
    return names(m, mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu)
