# mujoco's Python bindings are compiled (pybind11) and ship no stubs or py.typed, so a type checker
# sees none of mj_*, MjModel, mjtObj, ...: every attribute of the module is typed Any instead.
# Submodules (mujoco.viewer, mujoco.rollout, mujoco.egl, ...) still resolve to their sources.
from typing import Any

def __getattr__(name: str) -> Any: ...
