"""A plain-numpy snapshot of a task's MuJoCo world: geometry and cameras, for recordings.

`study/recording/writer.py` turns a snapshot into Rerun entities; keeping the MuJoCo side here means the
recording module never touches MuJoCo and a snapshot can be tested (and pickled) on its own.
"""

from __future__ import annotations

import mujoco
import numpy as np

from study.tasks.base import CAMERAS, Task

PARKED_BELOW_Z = -5.0  # tasks park unused objects at z = -20 (scene.PARKED)

# MuJoCo geom type -> the name the recording uses. Meshes and height fields do not occur here.
GEOM_TYPES = {
    int(mujoco.mjtGeom.mjGEOM_PLANE): "plane",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
}


def _mat_to_quat_xyzw(xmat: np.ndarray) -> np.ndarray:
    """Rotation matrix (row-major 9-vector) -> unit quaternion (x, y, z, w), Rerun's order."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(xmat, dtype=np.float64).ravel())
    if q[0] < 0:  # one sign for each rotation, so equal poses give equal numbers
        q = -q
    return np.array([q[1], q[2], q[3], q[0]], dtype=np.float64)


def scene_snapshot(task: Task) -> dict:
    """The world geometry and the three cameras of `task` as they are now (after `mj_forward`).

    Returns ``{"geoms": [...], "cameras": {...}}``. Each geom is a dict with ``name``, ``type``
    (box/sphere/capsule/cylinder/ellipsoid), ``size`` (MuJoCo's size vector: half-sizes, radius,
    half-length), ``pos`` (world, m), ``quat`` (world, x y z w), ``xmat`` (3x3), ``rgba`` (0..1),
    ``group`` and ``static`` (attached to the world body, so it never moves). The floor plane and
    geoms parked below ``z < -5`` are left out. Each camera has ``pos``, ``quat``, ``xmat`` (a
    MuJoCo camera looks along its local -z with +y up), ``fovy`` (degrees), ``resolution``
    (width, height) and ``orthographic``.
    """
    model, data = task.model, task.data
    geoms = []
    for g in range(model.ngeom):
        kind = GEOM_TYPES.get(int(model.geom_type[g]))
        pos = data.geom_xpos[g].astype(np.float64).copy()
        if kind is None or kind == "plane" or pos[2] < PARKED_BELOW_Z:
            continue
        xmat = data.geom_xmat[g].reshape(3, 3).astype(np.float64).copy()
        geoms.append({
            "name": model.geom(g).name or f"geom_{g}",
            "type": kind,
            "size": model.geom_size[g].astype(np.float64).copy(),
            "pos": pos,
            "quat": _mat_to_quat_xyzw(xmat),
            "xmat": xmat,
            "rgba": model.geom_rgba[g].astype(np.float64).copy(),
            "group": int(model.geom_group[g]),
            "static": bool(model.geom_bodyid[g] == 0),
        })
    projection = getattr(model, "cam_projection", None)  # mujoco >= 3.2.x; older: cam_orthographic
    if projection is None:
        projection = getattr(model, "cam_orthographic", np.zeros(model.ncam, dtype=int))
    cameras = {}
    for name in CAMERAS:
        c = model.camera(name).id
        xmat = data.cam_xmat[c].reshape(3, 3).astype(np.float64).copy()
        cameras[name] = {
            "pos": data.cam_xpos[c].astype(np.float64).copy(),
            "quat": _mat_to_quat_xyzw(xmat),
            "xmat": xmat,
            "fovy": float(model.cam_fovy[c]),
            "resolution": (int(task.size), int(task.size)),
            "orthographic": bool(projection[c]),
        }
    return {"geoms": geoms, "cameras": cameras}
