"""The packaged lamp model and name look-ups."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import mujoco


def lamp_model_path() -> Path:
    """Path of the packaged thesis lamp MJCF (identical to models/luxo.xml in the repository)."""
    return Path(str(resources.files("stc_mj") / "data" / "luxo.xml"))


def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """Compile an MJCF file (the packaged lamp when path is None)."""
    path = Path(path) if path is not None else lamp_model_path()
    if not path.is_file():
        raise FileNotFoundError(f"model file not found: {path}")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        text = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        raise ValueError(f"model {path} does not compile: {text or 'unknown error'}") from None


def names(m: mujoco.MjModel, obj: mujoco.mjtObj, count: int) -> tuple[str, ...]:
    return tuple(mujoco.mj_id2name(m, obj, i) or f"#{i}" for i in range(count))


def joint_names(m: mujoco.MjModel) -> tuple[str, ...]:
    return names(m, mujoco.mjtObj.mjOBJ_JOINT, m.njnt)


def actuator_names(m: mujoco.MjModel) -> tuple[str, ...]:
    return names(m, mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu)
