"""Small helpers for building MuJoCo scenes in code: look-at cameras, agents, boxes.

Agents are mocap bodies (kinematic: the study moves them, MuJoCo renders and resolves geometry).
Geom groups: 0 static world, 1 task objects, 2 occluders hidden in the task-complete view,
3 robot body, 4 human body, 5 markers shown only in the task-complete view. An ego camera hides
its own agent's group and the markers.
"""

from __future__ import annotations

import mujoco
import numpy as np

GROUP_STATIC, GROUP_OBJECTS, GROUP_OCCLUDER, GROUP_ROBOT, GROUP_HUMAN = 0, 1, 2, 3, 4
GROUP_WORLD_MARKER = 5  # legible markers drawn only in the task-complete (world) view
AGENT_GROUP = {"robot": GROUP_ROBOT, "human": GROUP_HUMAN}
# Both agents look alike: d_chi learns the other agent's figure from the robot's views of the
# human, and at test renders the robot as the human sees it (different figures were drawn wrongly).
AGENT_RGBA = {"robot": "0.7 0.66 0.6 1", "human": "0.7 0.66 0.6 1"}
PARKED = np.array([0.0, 0.0, -20.0])  # where unused objects wait, far below the floor


def look_at_quat(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) of a MuJoCo camera frame at `eye` looking at `target`, z up.

    A MuJoCo camera looks along its local -z with +y up, so the frame's columns are
    (right, up, -forward).
    """
    fwd = np.asarray(target, float) - np.asarray(eye, float)
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    mat = np.stack([right, up, -fwd], axis=1)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat.flatten())
    return quat


def pose_vector(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The 5-d pose a model sees: position and heading (x, y, z, sin yaw, cos yaw)."""
    fwd = np.asarray(target, float) - np.asarray(eye, float)
    yaw = np.arctan2(fwd[1], fwd[0])
    return np.array([eye[0], eye[1], eye[2], np.sin(yaw), np.cos(yaw)], dtype=np.float32)


def agent_xml(name: str, fovy: float = 50.0) -> str:
    """Two mocap bodies per agent: `<name>_eye` carries the camera, `<name>_body` the figure."""
    g, rgba = AGENT_GROUP[name], AGENT_RGBA[name]
    return f"""
    <body name="{name}_eye" mocap="true" pos="0 0 -20">
      <camera name="{name}" fovy="{fovy}"/>
    </body>
    <body name="{name}_body" mocap="true" pos="0 0 -20">
      <geom name="{name}_torso" type="capsule" fromto="0 0 -0.75 0 0 -0.25" size="0.13"
            rgba="{rgba}" group="{g}" contype="0" conaffinity="0"/>
      <geom name="{name}_head" type="sphere" pos="0 0 -0.05" size="0.1"
            rgba="{rgba}" group="{g}" contype="0" conaffinity="0"/>
    </body>"""


def box_geom(name: str, pos: str, size: str, rgba: str, group: int = GROUP_OBJECTS) -> str:
    """A visual box geom (no collisions: agents and props are placed kinematically)."""
    return (f'<geom name="{name}" type="box" pos="{pos}" size="{size}" rgba="{rgba}" '
            f'group="{group}" contype="0" conaffinity="0"/>')


def scene_xml(worldbody: str, size: int, seg_size: int, title: str) -> str:
    """Wrap a worldbody in a model with fast offscreen rendering settings (no shadows, no MSAA)."""
    off = max(3 * size, 2 * seg_size)  # batched rendering draws cameras side by side
    return f"""
<mujoco model="{title}">
  <visual>
    <quality shadowsize="0" offsamples="0"/>
    <global offwidth="{off}" offheight="{off}"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.45 0.45 0.45" specular="0 0 0"/>
  </visual>
  <worldbody>
    <light name="sun" directional="true" pos="0 0 4" dir="0.2 0.3 -1" castshadow="false"
           diffuse="0.5 0.5 0.5"/>
    <geom name="floor" type="plane" size="5 5 0.1" rgba="0.78 0.78 0.74 1" group="0"/>
    {worldbody}
  </worldbody>
</mujoco>"""


def fixed_camera(name: str, eye: np.ndarray, target: np.ndarray, fovy: float = 50.0,
                 orthographic: bool = False) -> str:
    """A static camera at `eye` looking at `target` (orthographic: `fovy` is the extent in m)."""
    q = look_at_quat(np.asarray(eye, float), np.asarray(target, float))
    pos = " ".join(f"{v:.4f}" for v in eye)
    quat = " ".join(f"{v:.6f}" for v in q)
    ortho = ' projection="orthographic"' if orthographic else ""
    return f'<camera name="{name}" pos="{pos}" quat="{quat}" fovy="{fovy}"{ortho}/>'
