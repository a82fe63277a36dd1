"""Robot geometry -> meshcat objects: Pinocchio's visual geometry as meshcat shapes, and the
materials of the arm and of its ghost."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin

#: Colour (0xRRGGBB) and opacity of the ghost arm at q_d(t).
GHOST_COLOR, GHOST_OPACITY = 0x2CA02C, 0.35

# Pinocchio's default meshColor when the URDF gives no <material>.
_NO_MATERIAL_GREY = (0.9, 0.9, 0.9, 1.0)
_ARM_GREY = 0x9DA3AD
# three.js cylinders and cones run along y; Pinocchio's (coal's) along z.
_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])


def _rgb(color: Sequence[float]) -> int:
    r, g, b = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in color[:3])
    return (r << 16) | (g << 8) | b


def _capsule(radius: float, length: float, n: int = 24) -> mg.TriangularMeshGeometry:
    """A capsule along z: a cylinder of ``length`` [m] capped by two half-spheres of ``radius``."""
    rings = []
    half = n // 4
    for k in range(half + 1):  # top cap, from the pole down to the equator
        a = 0.5 * np.pi * (1 - k / half)
        rings.append((radius * np.cos(a), 0.5 * length + radius * np.sin(a)))
    for k in range(half + 1):  # bottom cap, from the equator down to the pole
        a = 0.5 * np.pi * k / half
        rings.append((radius * np.cos(a), -0.5 * length - radius * np.sin(a)))
    phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    verts = np.array([[r * np.cos(p), r * np.sin(p), z] for r, z in rings for p in phi])
    faces = []
    for i in range(len(rings) - 1):
        for j in range(n):
            a, b = i * n + j, i * n + (j + 1) % n
            c, d = a + n, b + n
            faces += [[a, c, b], [b, c, d]]
    return mg.TriangularMeshGeometry(verts, np.array(faces))


def _mesh_arrays(geom: Any, kind: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertices, triangles) of a coal BVH mesh or convex polytope; None if it has none."""
    if kind == "bvh":
        if geom.num_tris == 0:
            return None
        verts = np.asarray(geom.vertices(), dtype=float)
        tris = np.array([[t[0], t[1], t[2]] for t in map(geom.tri_indices, range(geom.num_tris))])
        return verts, tris
    if kind == "convex":
        verts = np.asarray(geom.points(), dtype=float)
        tris = []
        for k in range(geom.num_polygons):
            poly = geom.polygons(k)
            idx = [poly[i] for i in range(poly.size())]
            tris += [[idx[0], idx[i], idx[i + 1]] for i in range(1, len(idx) - 1)]
        return (verts, np.array(tris)) if tris else None
    return None


def geometry_to_meshcat(obj: pin.GeometryObject) -> tuple[Any, np.ndarray] | None:
    """The meshcat geometry of a Pinocchio geometry object, and its fixed placement [4x4] in the
    object's frame (axis changes for cylinders and cones, scale for meshes read from file).

    None when the shape cannot be drawn (a plane, a half-space, an octree).
    """
    try:
        import coal
    except ImportError:  # pragma: no cover - coal comes with Pinocchio's wheels
        coal = None
    g = obj.geometry
    eye = np.eye(4)
    if coal is not None:
        if isinstance(g, coal.Box):
            return mg.Box((2.0 * np.asarray(g.halfSide)).tolist()), eye
        if isinstance(g, coal.Sphere):
            return mg.Sphere(float(g.radius)), eye
        if isinstance(g, coal.Ellipsoid):
            return mg.Ellipsoid(np.asarray(g.radii).tolist()), eye
        if isinstance(g, coal.Cylinder):
            return mg.Cylinder(2.0 * g.halfLength, radius=float(g.radius)), _Y_TO_Z
        if isinstance(g, coal.Cone):
            shape = mg.Cylinder(2.0 * g.halfLength, radiusTop=0.0, radiusBottom=float(g.radius))
            return shape, _Y_TO_Z
        if isinstance(g, coal.Capsule):
            return _capsule(float(g.radius), 2.0 * g.halfLength), eye
        kind = (
            "bvh"
            if isinstance(g, coal.BVHModelBase)
            else "convex"
            if isinstance(g, coal.ConvexBase)
            else ""
        )
        arrays = _mesh_arrays(g, kind)
        if arrays is not None:  # Pinocchio's parsed mesh: package:// resolved, scale applied
            return mg.TriangularMeshGeometry(*arrays), eye
    mesh = str(obj.meshPath)
    fmt = Path(mesh).suffix.lower().lstrip(".")
    if mesh and fmt in ("stl", "obj", "dae") and Path(mesh).is_file():
        if fmt == "stl":
            shape = mg.StlMeshGeometry.from_file(mesh)
        else:
            shape = mg.MeshGeometry(Path(mesh).read_text(encoding="utf-8", errors="replace"), fmt)
        scaled = np.diag([*np.asarray(obj.meshScale, dtype=float), 1.0])
        return shape, scaled
    return None


def materials(obj: pin.GeometryObject) -> tuple[mg.Material, mg.Material]:
    """(material of the arm, material of the ghost) for one geometry object."""
    color = tuple(float(c) for c in obj.meshColor)
    no_material = not obj.overrideMaterial and np.allclose(color, _NO_MATERIAL_GREY)
    rgb = _ARM_GREY if no_material else _rgb(color)
    # side=0: front faces only (three.js FrontSide); meshes' inner faces would otherwise speckle
    arm = mg.MeshPhongMaterial(color=rgb, opacity=color[3] if not no_material else 1.0, side=0)
    # The ghost is drawn a little behind in depth, so where it coincides with the arm (good
    # tracking) the arm's own surface shows, and the ghost only where the two differ.
    ghost = mg.MeshPhongMaterial(
        color=GHOST_COLOR,
        side=0,
        opacity=GHOST_OPACITY,
        transparent=True,
        depthWrite=False,
        polygonOffset=True,
        polygonOffsetFactor=2.0,
        polygonOffsetUnits=4.0,
    )
    return arm, ghost
