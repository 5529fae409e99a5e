"""The compiled MuJoCo model drawn in viser: one frame per body, its visible geoms as meshes.

Poses come from MuJoCo's own kinematics on a host `MjData` (`mj_kinematics` of a qpos),
so the page draws exactly what either backend simulates, and a ghost (a semi-transparent
copy at a future step of the elite rollout) is the same drawing at another qpos. Geoms of
group 3 and above are collision-only by MuJoCo convention: a body is drawn by its visual
geoms, or by its collision geoms where it has no visual ones (Spot's pack has only those).
"""

from __future__ import annotations

import mujoco
import numpy as np
import trimesh
import viser

VISIBLE_GROUPS = 3  # groups 0, 1, 2
# A body is redrawn only when it moved more than this since it was last drawn (m, and
# quaternion components): a still robot costs the browser no frames.
MOVED_M, TURNED = 1e-4, 1e-4
_GT = mujoco.mjtGeom


def geom_mesh(model: mujoco.MjModel, geom: int) -> trimesh.Trimesh | None:
    """The geom's surface in its own frame, or None for what is not drawn as a mesh."""
    kind, size = model.geom_type[geom], model.geom_size[geom]
    if kind == _GT.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    if kind == _GT.mjGEOM_ELLIPSOID:
        sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        sphere.apply_scale(size[:3])
        return sphere
    if kind == _GT.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[12, 12])
    if kind == _GT.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24)
    if kind == _GT.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * size[:3])
    if kind == _GT.mjGEOM_MESH:
        mesh = model.geom_dataid[geom]
        first, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        face, faces = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        vertices = model.mesh_vert[first : first + count]
        return trimesh.Trimesh(vertices, model.mesh_face[face : face + faces], process=False)
    return None  # planes (the grid stands in) and height fields


# Collision geoms drawn in place of missing visuals carry debug colours (Spot's pack: white,
# 75% opaque); they are drawn opaque in this colour instead.
STAND_IN_RGBA = np.array([0.95, 0.75, 0.15, 1.0])


def geom_rgba(model: mujoco.MjModel, geom: int) -> np.ndarray:
    if model.geom_group[geom] >= VISIBLE_GROUPS:
        return STAND_IN_RGBA
    material = model.geom_matid[geom]
    return model.mat_rgba[material] if material >= 0 else model.geom_rgba[geom]


def drawn_geoms(model: mujoco.MjModel) -> list[int]:
    visual = {int(model.geom_bodyid[g]) for g in range(model.ngeom) if model.geom_group[g] < VISIBLE_GROUPS}
    return [
        g for g in range(model.ngeom) if model.geom_group[g] < VISIBLE_GROUPS or int(model.geom_bodyid[g]) not in visual
    ]


class ModelDrawing:
    """One copy of the model's moving bodies under `root` (the plant, or a ghost)."""

    def __init__(self, server: viser.ViserServer, model: mujoco.MjModel, root: str, opacity: float = 1.0) -> None:
        self.server = server
        self.model = model
        self.data = mujoco.MjData(model)
        self.frames: dict[int, viser.FrameHandle] = {}
        self.meshes: dict[int, tuple[viser.MeshHandle, np.ndarray, dict]] = {}  # geom -> handle, vertices, rest
        self._scales: dict[int, float] = {}
        self._drawn: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # body -> the pose last sent
        static = root == "/plant"  # world-body geoms (walls, markers) are drawn once, with the plant
        for geom in drawn_geoms(model):
            body = int(model.geom_bodyid[geom])
            if body == 0 and not static:
                continue
            mesh = geom_mesh(model, geom)
            rgba = geom_rgba(model, geom)
            if mesh is None or rgba[3] == 0:
                continue
            if body and body not in self.frames:
                self.frames[body] = server.scene.add_frame(f"{root}/body{body}", show_axes=False)
            parent = f"{root}/body{body}" if body else f"{root}/static"
            vertices = np.asarray(mesh.vertices, dtype=np.float32)
            rest = {
                "name": f"{parent}/geom{geom}",
                "faces": np.asarray(mesh.faces, dtype=np.uint32),
                "color": tuple(int(255 * c) for c in rgba[:3]),
                "opacity": min(float(rgba[3]), opacity) if opacity < 1 or rgba[3] < 1 else None,
                "position": model.geom_pos[geom],
                "wxyz": model.geom_quat[geom],
                "cast_shadow": opacity == 1.0,
            }
            self.meshes[geom] = (server.scene.add_mesh_simple(vertices=vertices, **rest), vertices, rest)

    def scale_body(self, body: int, scale: float) -> None:
        """Draw a body's geoms `scale` times their nominal size, as the episode's randomised
        object is simulated (geom sizes scaled about each geom's own frame)."""
        if self._scales.get(body, 1.0) == scale:
            return
        self._scales[body] = scale
        for geom, (handle, vertices, rest) in list(self.meshes.items()):
            if int(self.model.geom_bodyid[geom]) == body:
                handle.remove()
                scaled = self.server.scene.add_mesh_simple(vertices=vertices * scale, **rest)
                self.meshes[geom] = (scaled, vertices, rest)

    def show(self, qpos: np.ndarray) -> None:
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        for body, frame in self.frames.items():
            position, wxyz = self.data.xpos[body], self.data.xquat[body]
            last = self._drawn.get(body)
            still = last is not None and np.abs(position - last[0]).max() < MOVED_M
            if still and np.abs(wxyz - last[1]).max() < TURNED:
                continue
            frame.position, frame.wxyz = position, wxyz
            self._drawn[body] = (position.copy(), wxyz.copy())

    def set_visible(self, visible: bool) -> None:
        for frame in self.frames.values():
            frame.visible = visible
