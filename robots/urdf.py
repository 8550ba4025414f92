"""URDF files: parsing errors, unique file names, and a pybullet-ready copy.

pybullet and pinocchio read the same URDF, but pybullet needs a few
adjustments to give the *same* dynamics as pinocchio (docs/robots.md):

* a link without ``<inertial>`` silently gets mass 1 in pybullet (pinocchio
  gives it mass 0).  Massless leaf links hanging on fixed joints (sensor and
  tool frames: the iCub has 170 of them) are removed from the pybullet copy;
  any other link without an inertial gets an explicit zero one;
* pybullet places a body's base at its *inertial* frame and, in
  ``calculateInverseDynamics``, expresses gravity in that frame: a rotated
  root inertial (the iCub's ``root_link``) tilts gravity.  The copy rewrites
  the root inertial with the same tensor expressed in the link frame
  (``I' = R I Rᵀ``, no rotation), which changes nothing physically;
* joint axes are written normalised (the iCub's are given to 6 digits;
  pinocchio normalises them, pybullet would warn and normalise in float);
* joint damping and friction (``<dynamics>``, 0.5 on the iiwa) are zeroed:
  the pinocchio model has neither;
* ``package://`` and relative mesh paths are made absolute (the copy lives in
  another directory), or visuals/collisions are dropped on request;
* pybullet caches URDFs by file name, so every written file has a
  content-addressed name of its own (:func:`write_unique`).

Pinocchio always loads the user's original file; only pybullet loads the copy.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from wbc.errors import FileFormatError

_CACHE_DIR: Path | None = None


def cache_dir() -> Path:
    """Directory where generated URDFs are written (one per user, in the temp dir)."""
    global _CACHE_DIR
    if _CACHE_DIR is None:
        uid = os.getuid() if hasattr(os, "getuid") else 0
        _CACHE_DIR = Path(tempfile.gettempdir()) / f"robots-urdf-{uid}"
        _CACHE_DIR.mkdir(parents=True, exist_ok=True)
    return _CACHE_DIR


def write_unique(text: str, stem: str) -> Path:
    """Write ``text`` to ``<cache>/<stem>-<sha1>.urdf`` (atomic) and return the path.

    The name depends on the content, so two different descriptions never share
    a file name (pybullet caches by name) and the same description is reused.
    """
    digest = hashlib.sha1(text.encode()).hexdigest()[:16]
    path = cache_dir() / f"{stem}-{digest}.urdf"
    if not path.exists():
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    return path


def parse(path: str | os.PathLike) -> ET.Element:
    """Parse a URDF file; :class:`FileFormatError` names the path and the parser's message."""
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(p, "no such URDF file")
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as e:
        raise FileFormatError(p, f"not a valid XML/URDF file: {e}") from None
    if root.tag != "robot":
        if root.tag == "mujoco":
            raise FileFormatError(p, "is an MJCF model (<mujoco>), not a URDF: robots.from_mjcf reads it, for "
                                     "robots.KinematicPlant; pybullet's plants need a URDF")
        raise FileFormatError(p, f"the root element is <{root.tag}>, a URDF needs <robot>")
    return root


def inertia_tensor(inertial: ET.Element) -> np.ndarray:
    """The (3, 3) rotational inertia (kg·m², about the centre of mass, in the inertial frame) of an ``<inertial>``."""
    tensor = inertial.find("inertia")
    I = np.zeros((3, 3))
    if tensor is not None:
        for k, (i, j) in _INERTIA_KEYS.items():
            I[i, j] = I[j, i] = float(tensor.get(k, "0"))
    return I


def _mass(inertial: ET.Element) -> float:
    m = inertial.find("mass")
    return float(m.get("value", "0")) if m is not None else 0.0


def check_inertials(root: ET.Element, path: str | os.PathLike, fixed_base: bool = True) -> None:
    """Refuse inertial data that no physical body has, naming the link and the value (:class:`FileFormatError`).

    For every ``<inertial>``: the mass ``m`` (kg) and the six tensor entries
    must be finite numbers; ``m ≥ 0``; the rotational inertia ``I`` about the
    centre of mass must be positive semi-definite (``λ_min(I) ≥ −10⁻⁹ λ_max``:
    a point mass or a thin rod has zero eigenvalues, an indefinite tensor is
    no body's, and it makes ``M(q)`` indefinite).  A zero mass is accepted
    only for a massless frame (``I = 0`` as well: sensor and tool frames) or
    for the root of a fixed base (its inertia never enters ``M(q)``); a zero
    mass carrying a non-zero tensor is refused.  Finally every movable joint
    must move some inertia: a joint whose child subtree is massless gives
    ``M(q)`` a zero row and column (singular at every ``q``) and is refused.
    """
    links = {l.get("name"): l for l in root.findall("link")}
    children: dict[str, list[str]] = {}
    parent_of: dict[str, str] = {}
    movable: list[tuple[str, str]] = []
    for j in root.findall("joint"):
        pe, ce = j.find("parent"), j.find("child")
        if pe is None or ce is None:
            continue
        children.setdefault(pe.get("link"), []).append(ce.get("link"))
        parent_of[ce.get("link")] = pe.get("link")
        if j.get("type") != "fixed":
            movable.append((j.get("name"), ce.get("link")))
    roots = [n for n in links if n not in parent_of]
    carries: dict[str, bool] = {}
    for name, link in links.items():
        inertial = link.find("inertial")
        carries[name] = False
        if inertial is None:
            continue
        try:
            m = _mass(inertial)
            I = inertia_tensor(inertial)
        except ValueError as e:
            raise FileFormatError(path, f"link {name!r}: inertial values are not numbers ({e})") from None
        if not (np.isfinite(m) and np.isfinite(I).all()):
            raise FileFormatError(path, f"link {name!r}: inertial holds NaN or inf (mass {m!r}, tensor {I.tolist()})")
        if m < 0:
            raise FileFormatError(path, f"link {name!r} has a negative mass, {m!r} kg; a mass must be >= 0 kg")
        lam = np.linalg.eigvalsh(I)
        if lam[0] < -1e-9 * max(abs(lam[-1]), abs(lam[0])):
            raise FileFormatError(
                path, f"link {name!r}: its inertia tensor is not positive semi-definite (eigenvalues "
                f"{', '.join(f'{v:.6g}' for v in lam)} kg·m²; ixx ixy ixz iyy iyz izz = "
                f"{I[0, 0]:.6g} {I[0, 1]:.6g} {I[0, 2]:.6g} {I[1, 1]:.6g} {I[1, 2]:.6g} {I[2, 2]:.6g})")
        if m == 0 and lam[-1] > 0 and not (fixed_base and name in roots):
            raise FileFormatError(path, f"link {name!r} has mass 0 kg but an inertia tensor (eigenvalues "
                                  f"{', '.join(f'{v:.6g}' for v in lam)} kg·m²): give it its mass, or remove its inertial")
        carries[name] = m > 0 or lam[-1] > 0

    def subtree_carries(link: str) -> bool:
        stack = [link]
        while stack:
            n = stack.pop()
            if carries.get(n, False):
                return True
            stack.extend(children.get(n, ()))
        return False

    for joint, child in movable:
        if child in links and not subtree_carries(child):  # a dangling child: pinocchio's parser says so
            raise FileFormatError(path, f"joint {joint!r} moves only massless links (link {child!r} and its children "
                                  "have mass 0 kg and no inertia): the mass matrix M(q) would be singular")


def scale_inertials(root: ET.Element, scale: Mapping[str, float]) -> None:
    """Multiply the mass and the rotational inertia of the named links by their factor, in place.

    ``m' = s m``, ``I' = s I`` (about the centre of mass, which stays where it
    is): the link's spatial inertia is multiplied by ``s``.  With one factor
    for every link, ``M(q)``, ``C(q, q̇) q̇`` and ``G(q)`` — all linear in the
    spatial inertias — are multiplied by ``s`` exactly.
    """
    for link in root.findall("link"):
        s = scale.get(link.get("name"))
        inertial = link.find("inertial")
        if s is None or s == 1.0 or inertial is None:
            continue
        m = inertial.find("mass")
        if m is not None:
            m.set("value", repr(float(m.get("value", "0")) * s))
        tensor = inertial.find("inertia")
        if tensor is not None:
            for k in _INERTIA_KEYS:
                tensor.set(k, repr(float(tensor.get(k, "0")) * s))


def _resolve_mesh(filename: str, urdf_dir: Path, package_dirs: Sequence[Path]) -> str | None:
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        pkg, _, rel = rest.partition("/")
        for d in package_dirs:
            for cand in (d / pkg / rel, d / rel):
                if cand.is_file():
                    return str(cand)
        return None
    if filename.startswith("file://"):
        filename = filename[len("file://"):]
    cand = Path(filename)
    if not cand.is_absolute():
        cand = urdf_dir / cand
    return str(cand) if cand.is_file() else None


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


_INERTIA_KEYS = {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1), "iyz": (1, 2), "izz": (2, 2)}


def _unrotate_inertial(inertial: ET.Element) -> None:
    origin = inertial.find("origin")
    if origin is None:
        return
    rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
    if not any(rpy):
        return
    R = _rpy_matrix(*rpy)
    tensor = inertial.find("inertia")
    vals = {k: float(tensor.get(k, "0")) for k in _INERTIA_KEYS} if tensor is not None else {}
    I = np.zeros((3, 3))
    for k, (i, j) in _INERTIA_KEYS.items():
        I[i, j] = I[j, i] = vals.get(k, 0.0)
    Iw = R @ I @ R.T
    origin.set("rpy", "0 0 0")
    if tensor is not None:
        for k, (i, j) in _INERTIA_KEYS.items():
            tensor.set(k, repr(float(Iw[i, j])))


def _rpy_of(R: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw with ``R = Rz(y) Ry(p) Rx(r)`` (the URDF convention)."""
    p = float(np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])))
    if abs(abs(p) - np.pi / 2) < 1e-9:  # gimbal lock: put everything in yaw
        return 0.0, p, float(np.arctan2(-R[0, 1], R[1, 1]))
    return float(np.arctan2(R[2, 1], R[2, 2])), p, float(np.arctan2(R[1, 0], R[0, 0]))


def _principal_inertial(inertial: ET.Element) -> None:
    """Rewrite an inertial in its principal axes (diagonal tensor, rotated origin).

    btMultiBody keeps diagonal inertias only and diagonalises a full tensor
    with an iterative method to float-like precision (a 1.5e-5 relative
    acceleration error measured on the iCub); an exact eigen-decomposition
    here leaves it nothing to approximate.
    """
    origin = inertial.find("origin")
    tensor = inertial.find("inertia")
    if tensor is None:
        return
    rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()] if origin is not None else [0.0, 0.0, 0.0]
    vals = {k: float(tensor.get(k, "0")) for k in _INERTIA_KEYS}
    if vals["ixy"] == vals["ixz"] == vals["iyz"] == 0.0:
        return
    I = np.zeros((3, 3))
    for k, (i, j) in _INERTIA_KEYS.items():
        I[i, j] = I[j, i] = vals[k]
    R0 = _rpy_matrix(*rpy)
    lam, V = np.linalg.eigh(I)
    if np.linalg.det(V) < 0:
        V[:, 2] = -V[:, 2]
    R = R0 @ V
    if origin is None:
        origin = ET.SubElement(inertial, "origin", xyz="0 0 0")
    origin.set("rpy", " ".join(repr(v) for v in _rpy_of(R)))
    for k, v in zip(("ixx", "iyy", "izz"), lam):
        tensor.set(k, repr(float(v)))
    for k in ("ixy", "ixz", "iyz"):
        tensor.set(k, "0")


class MissingMeshWarning(UserWarning):
    """A collision mesh of a URDF cannot be found: the link has no collision shape in pybullet."""


def _mesh_dirs(src: Path, package_dirs: Sequence[str | os.PathLike]) -> list[Path]:
    return [Path(d) for d in package_dirs] + [src.parent, src.parent.parent, src.parent.parent.parent]


def missing_collision_meshes(path: str | os.PathLike, package_dirs: Sequence[str | os.PathLike] = ()) -> dict[str, list[str]]:
    """``{link: [mesh file names]}`` of the ``<collision>`` meshes that cannot be found.

    ``package://pkg/rel`` is looked up as ``<dir>/pkg/rel`` and ``<dir>/rel``
    for every ``dir`` of ``package_dirs`` and the URDF's directory and its two
    parents; a relative path from the URDF's directory.  pybullet refuses a
    URDF with such a mesh ("Cannot load URDF file") and pinocchio's geometry
    builder raises; the copy that pybullet loads (:func:`bullet_copy`) drops
    the element, and the world built on it refuses distance queries that
    would need it (:class:`robots.geometry.BulletWorld`).
    """
    src = Path(path)
    root = parse(src)
    dirs = _mesh_dirs(src, package_dirs)
    out: dict[str, list[str]] = {}
    for link in root.findall("link"):
        for el in link.findall("collision"):
            mesh = el.find("geometry/mesh")
            if mesh is not None and _resolve_mesh(mesh.get("filename", ""), src.parent, dirs) is None:
                out.setdefault(link.get("name"), []).append(mesh.get("filename", ""))
    return out


def bullet_copy(
    path: str | os.PathLike,
    *,
    package_dirs: Sequence[str | os.PathLike] = (),
    keep_visuals: bool = False,
    keep_collisions: bool = True,
    inertia_scale: Mapping[str, float] | None = None,
) -> Path:
    """A pybullet-ready copy of the URDF at ``path`` (see the module docstring).

    Meshes that cannot be found are dropped with their ``<visual>`` or
    ``<collision>`` element (pybullet would refuse the file); a dropped
    collision mesh is reported by a :class:`MissingMeshWarning` naming the
    link (see :func:`missing_collision_meshes`).  ``inertia_scale``
    (``{link: factor}``) scales masses and inertias as the pinocchio model
    does (:func:`scale_inertials`).  Returns the path of the copy
    (content-addressed name).
    """
    src = Path(path)
    root = parse(src)
    if inertia_scale:
        scale_inertials(root, inertia_scale)
    dirs = _mesh_dirs(src, package_dirs)
    dropped: dict[str, list[str]] = {}
    links = {l.get("name"): l for l in root.findall("link")}
    joints = root.findall("joint")
    # prune massless leaves on fixed joints, repeatedly (a chain of frames)
    changed = True
    while changed:
        changed = False
        parents = {j.find("parent").get("link") for j in joints if j.find("parent") is not None}
        for j in list(joints):
            child_el = j.find("child")
            if child_el is None:
                continue
            child = child_el.get("link")
            link = links.get(child)
            if j.get("type") == "fixed" and child not in parents and link is not None and link.find("inertial") is None:
                root.remove(j)
                root.remove(link)
                joints.remove(j)
                del links[child]
                changed = True
    children = {j.find("child").get("link") for j in joints if j.find("child") is not None}
    for name, link in links.items():
        inertial = link.find("inertial")
        if inertial is None:
            inertial = ET.SubElement(link, "inertial")
            ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
            ET.SubElement(inertial, "mass", value="0")
            ET.SubElement(inertial, "inertia", ixx="0", ixy="0", ixz="0", iyy="0", iyz="0", izz="0")
        if name not in children:  # the root link
            _unrotate_inertial(inertial)
        else:
            _principal_inertial(inertial)
        for tag, keep in (("visual", keep_visuals), ("collision", keep_collisions)):
            for el in link.findall(tag):
                if not keep:
                    link.remove(el)
                    continue
                mesh = el.find("geometry/mesh")
                if mesh is not None:
                    resolved = _resolve_mesh(mesh.get("filename", ""), src.parent, dirs)
                    if resolved is None:
                        link.remove(el)
                        if tag == "collision":
                            dropped.setdefault(name, []).append(mesh.get("filename", ""))
                    else:
                        mesh.set("filename", resolved)
    # the simulated plant matches the damping-free pinocchio model
    for j in joints:
        axis = j.find("axis")
        if axis is not None:  # pinocchio normalises joint axes: write them normalised
            a = np.array([float(v) for v in axis.get("xyz", "1 0 0").split()])
            n = float(np.linalg.norm(a))
            if n > 0 and abs(n - 1.0) > 1e-15:
                axis.set("xyz", " ".join(repr(float(v)) for v in a / n))
        dyn = j.find("dynamics")
        if dyn is not None:
            dyn.set("damping", "0")
            dyn.set("friction", "0")
    if dropped:
        warnings.warn(
            f"{src}: collision meshes not found, these links have no collision shape and distance queries "
            f"refuse them: " + "; ".join(f"{k} ({', '.join(v)})" for k, v in dropped.items())
            + " — pass the directory that holds the mesh package in package_dirs",
            MissingMeshWarning, stacklevel=2)
    text = ET.tostring(root, encoding="unicode")
    return write_unique(text, f"bullet-{src.stem}-{root.get('name', 'robot')}")
