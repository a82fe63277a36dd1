"""Robot geometry -> meshcat objects: Pinocchio's visual geometry as meshcat shapes, their colours
(the meshes' own, else the URDF's materials), points that bound them, and the materials of the
arm and of its ghost.

Colours: a mesh file is read through trimesh, and its parts keep the colours the file gives them
(a COLLADA material's diffuse colour, an OBJ/MTL material, vertex or face colours, a texture
sampled at the vertices), drawn as vertex colours. A visual whose mesh carries no colour, and every
box, cylinder or sphere, takes the colour of its URDF ``<material>`` (read with yourdfpy, named
materials resolved from the ``<robot>``'s own), else a neutral grey.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import trimesh
import yourdfpy
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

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


def urdf_colors(source: str | os.PathLike[str]) -> dict[str, tuple[float, float, float, float]]:
    """The RGBA colour (each in [0, 1]) of every URDF visual that has a ``<material>`` colour, by
    Pinocchio's geometry name ``<link>_<k>`` (the k-th ``<visual>`` of the link); named materials
    are resolved from the ``<robot>``'s own. Read with yourdfpy; no meshes are loaded.

    A file that is not a plain URDF (a DOCTYPE, which the XML parser would expand, or XML it
    cannot read) gives no colours: the robot is drawn with Pinocchio's, which read the same
    ``<material>`` elements.
    """
    path = Path(source)
    try:
        if b"<!DOCTYPE" in path.read_bytes():
            return {}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    except Exception:  # noqa: BLE001 - colours only; Pinocchio already parsed the same file
        return {}
    named = {m.name: m.color for m in urdf.robot.materials if m.name and m.color is not None}
    out: dict[str, tuple[float, float, float, float]] = {}
    for link in urdf.robot.links:
        for k, visual in enumerate(link.visuals):
            material = visual.material
            if material is None:
                continue
            color = material.color if material.color is not None else named.get(material.name)
            if color is not None:
                rgba = np.asarray(color.rgba, dtype=float).reshape(-1)
                out[f"{link.name}_{k}"] = tuple(float(c) for c in rgba[:4])  # type: ignore[misc]
    return out


def _part_colors(part: Any) -> np.ndarray | None:
    """RGB colours in [0, 1] of one trimesh part's vertices, as its file gives them; None if the
    file gives the part no colour."""
    visual = part.visual
    n = len(part.vertices)
    if isinstance(visual, trimesh.visual.ColorVisuals):
        if not visual.defined:
            return None
        return np.asarray(visual.vertex_colors, dtype=float)[:, :3] / 255.0
    if isinstance(visual, trimesh.visual.TextureVisuals):
        material = visual.material
        if getattr(material, "image", None) is not None and visual.uv is not None:
            return np.asarray(visual.to_color().vertex_colors, dtype=float)[:, :3] / 255.0
        main = getattr(material, "main_color", None)
        if main is not None:
            return np.tile(np.asarray(main, dtype=float)[:3] / 255.0, (n, 1))
    return None


def mesh_from_file(
    path: str | os.PathLike[str], scale: Sequence[float], color: Sequence[float] | None = None
) -> mg.TriangularMeshGeometry | None:
    """A mesh file read through trimesh as one meshcat mesh, ``scale`` applied to its vertices [m].

    The parts of the file (a COLLADA scene's nodes, placed by its own transforms) keep their
    colours as vertex colours (``.color``, RGB in [0, 1]); parts without one take ``color`` (RGB
    or RGBA in [0, 1], default grey). When no part has a colour the mesh has none (``.color`` is
    None). None when trimesh cannot read the file or it holds no triangles.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scene = trimesh.load(str(path), force="scene")
    except Exception:  # noqa: BLE001 - then Pinocchio's own copy of the mesh is drawn
        return None
    parts = [g for g in scene.dump(concatenate=False) if isinstance(g, trimesh.Trimesh)]
    parts = [g for g in parts if len(g.faces)]
    if not parts:
        return None
    grey = [(_ARM_GREY >> 16) & 255, (_ARM_GREY >> 8) & 255, _ARM_GREY & 255]
    fallback = np.asarray(color, dtype=float)[:3] if color is not None else np.array(grey) / 255
    verts, faces, colors, offset, any_color = [], [], [], 0, False
    for part in parts:
        own = _part_colors(part)
        any_color |= own is not None
        colors.append(own if own is not None else np.tile(fallback, (len(part.vertices), 1)))
        verts.append(np.asarray(part.vertices, dtype=float))
        faces.append(np.asarray(part.faces, dtype=np.int64) + offset)
        offset += len(part.vertices)
    factors = np.asarray(scale, dtype=float).reshape(3)
    triangles = np.vstack(faces)
    if np.prod(factors) < 0:  # a mirroring scale turns the faces inside out: turn them back
        triangles = triangles[:, ::-1]
    return mg.TriangularMeshGeometry(
        np.vstack(verts) * factors, triangles, color=np.vstack(colors) if any_color else None
    )


def geometry_to_meshcat(
    obj: pin.GeometryObject, color: Sequence[float] | None = None
) -> tuple[Any, np.ndarray] | None:
    """The meshcat geometry of a Pinocchio geometry object, and its fixed placement [4x4] in the
    object's frame (axis changes for cylinders and cones).

    A mesh file is read through trimesh with its own colours (:func:`mesh_from_file`; parts
    without one take ``color``, RGBA in [0, 1]), its ``<mesh scale>`` applied; if trimesh cannot
    read it, Pinocchio's parsed copy is drawn, without colours. None when the shape cannot be
    drawn (a plane, a half-space, an octree).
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
    mesh = str(obj.meshPath)
    if mesh and Path(mesh).is_file():
        drawn = mesh_from_file(mesh, np.asarray(obj.meshScale, dtype=float), color)
        if drawn is not None:
            return drawn, eye
    if coal is not None:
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
    return None


def shape_points(shape: Any, intrinsic: np.ndarray) -> tuple[np.ndarray, float]:
    """Points [m] in the geometry object's frame and a radius [m] such that the drawn shape lies
    inside their convex hull grown by the radius (used to frame the camera).

    Meshes give the vertices of a polytope circumscribing them (:func:`outline`), boxes their
    corners, spheres their centre and radius, cylinders and cones (along y in three.js, turned by
    ``intrinsic``) two 32-gons circumscribing their end circles, ellipsoids the corners of their
    bounding box.
    """
    if isinstance(shape, mg.TriangularMeshGeometry):
        return _placed(outline(np.asarray(shape.vertices, dtype=float)), intrinsic), 0.0
    if isinstance(shape, mg.Sphere) and not isinstance(shape, mg.Ellipsoid):
        return _placed(np.zeros((1, 3)), intrinsic), float(shape.radius)
    if isinstance(shape, (mg.Box, mg.Ellipsoid)):
        half = (
            0.5 * np.asarray(shape.lengths, dtype=float)
            if isinstance(shape, mg.Box)
            else np.asarray(shape.radii, dtype=float)
        )
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        return _placed(corners * half, intrinsic), 0.0
    if isinstance(shape, mg.Cylinder):
        n = 32
        r = max(float(shape.radiusTop), float(shape.radiusBottom)) / np.cos(np.pi / n)
        phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        ring = np.column_stack([r * np.cos(phi), np.zeros(n), r * np.sin(phi)])
        h = 0.5 * float(shape.height)
        pts = np.vstack([ring + [0.0, -h, 0.0], ring + [0.0, h, 0.0]])
        return _placed(pts, intrinsic), 0.0
    return np.zeros((0, 3)), 0.0


def outline(vertices: np.ndarray, directions: int = 96) -> np.ndarray:
    """Vertices of a convex polytope that contains every point of ``vertices`` (n x 3 [m]).

    The polytope is bounded by the planes touching the points from ``directions`` directions
    spread over the sphere and from +-x, +-y, +-z, so it circumscribes their convex hull (within
    a few % of its size with 96 directions, exactly along the axes) with ~2 x ``directions``
    vertices instead of the mesh's thousands. Flat or
    degenerate point sets give their hull's vertices (or all of them).
    """
    pts = np.asarray(vertices, dtype=float)
    k = np.arange(directions) + 0.5
    polar, azimuth = np.arccos(1.0 - 2.0 * k / directions), np.pi * (1.0 + 5**0.5) * k
    u = np.vstack([
        np.column_stack(
            [np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)]
        ),
        np.eye(3),
        -np.eye(3),  # the mesh's own extents along its axes stay exact
    ])
    support = (pts @ u.T).max(axis=0)
    try:  # the points' mean lies inside their hull (strictly, unless the set is flat)
        planes = HalfspaceIntersection(np.column_stack([u, -support]), pts.mean(axis=0))
        return np.asarray(planes.intersections, dtype=float)
    except (QhullError, ValueError):
        try:
            return pts[ConvexHull(pts).vertices]
        except (QhullError, ValueError):
            return pts


def _placed(points: np.ndarray, placement: np.ndarray) -> np.ndarray:
    return points @ placement[:3, :3].T + placement[:3, 3]


def materials(
    obj: pin.GeometryObject,
    shape: Any = None,
    color: Sequence[float] | None = None,
) -> tuple[mg.Material, mg.Material]:
    """(material of the arm, material of the ghost) for one geometry object.

    A ``shape`` with vertex colours is drawn in them; otherwise the arm takes ``color`` (RGBA in
    [0, 1], the URDF material's) if given, else Pinocchio's colour for the object, else grey.
    """
    if color is None:
        color = tuple(float(c) for c in obj.meshColor)
        if not obj.overrideMaterial and np.allclose(color, _NO_MATERIAL_GREY):
            color = None
    # side=0: front faces only (three.js FrontSide); meshes' inner faces would otherwise speckle
    if getattr(shape, "color", None) is not None:
        arm = mg.MeshPhongMaterial(color=0xFFFFFF, vertexColors=True, side=0)
    elif color is None:
        arm = mg.MeshPhongMaterial(color=_ARM_GREY, opacity=1.0, side=0)
    else:
        alpha = float(color[3]) if len(color) > 3 else 1.0
        arm = mg.MeshPhongMaterial(
            color=_rgb(color), opacity=alpha, transparent=alpha < 1.0, side=0
        )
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
