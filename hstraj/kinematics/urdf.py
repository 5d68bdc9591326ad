"""URDF safety and resolution: what is checked before Pinocchio (or a mesh loader) sees a URDF.

`validate_urdf` parses a URDF with defusedxml (no DTD, no entities: a billion-laughs file or
an external entity is refused at once) and checks that every mesh and texture it names
resolves inside the robot's own folder or its package folders (`resolve_resource`) to a
regular file; `check_geometry_files` bounds the meshes' sizes before they are loaded.
``example-robot-data:NAME`` sources are resolved to their URDF file and package folder
without loading the robot. No Pinocchio here.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import ParseError

import defusedxml.ElementTree as DefusedET
from defusedxml import DefusedXmlException

from hstraj.errors import RobotError
from hstraj.io.files import (
    MAX_MESH_BYTES,
    MAX_MESHES_BYTES,
    MAX_URDF_BYTES,
    FileProblem,
    check_regular,
    read_bounded,
)

__all__ = [
    "ERD_PREFIX", "MAX_LINKS", "check_geometry_files", "check_model_size", "geometry_files",
    "resolve_resource", "validate_urdf",
]

#: Most links (and joints) of a URDF hstraj loads: Pinocchio's recursive parser overflows
#: the C stack on chains of a few thousand (5000 crash it; 3000 do not, on an 8 MB stack).
MAX_LINKS = 1000

# A robot source naming an example-robot-data robot: "example-robot-data:ur5".
ERD_PREFIX = "example-robot-data:"
_PACKAGE = "package://"


def _inside(path: Path, roots: Sequence[Path]) -> bool:
    return any(path == root or path.is_relative_to(root) for root in roots)


def resolve_resource(filename: str, roots: Sequence[str | os.PathLike[str]]) -> Path:
    """Resolve a mesh or texture file name of a URDF the way Pinocchio does, but safely.

    Pinocchio joins a ``package://`` or relative name with each folder of ``roots`` in
    order and takes the first file that exists; an absolute name is taken as it is. This
    function finds the same file and refuses it unless it lies inside one of ``roots``
    (symbolic links followed), so ``../../etc/passwd`` or ``/etc/passwd`` cannot be read.

    Args:
        filename: the ``filename`` attribute of a ``<mesh>`` or ``<texture>``.
        roots: allowed folders, in search order: the URDF's folder first, then the package
            folders (each one holds package folders: ``package://pkg/x`` is ``root/pkg/x``).

    Returns:
        The resolved absolute path of the file.

    Raises:
        RobotError: ``file://`` or another URI scheme, a path outside ``roots``, or no such file.
    """
    name = filename.strip()
    allowed = [Path(r).resolve() for r in roots]
    if name.lower().startswith("file://"):
        raise RobotError(
            f"mesh '{filename}': file:// URIs are refused; give a path relative to the URDF's "
            "folder or a package:// URI"
        )
    if "://" in name and not name.startswith(_PACKAGE):
        raise RobotError(
            f"mesh '{filename}': only package:// URIs and plain paths are supported, not "
            f"'{name.split('://', 1)[0]}://'"
        )
    rest = name[len(_PACKAGE):] if name.startswith(_PACKAGE) else name
    if not rest:
        raise RobotError(f"a mesh or texture has an empty file name ('{filename}'); fix the URDF")
    if Path(rest).is_absolute():
        if name.startswith(_PACKAGE):
            raise RobotError(f"mesh '{filename}': a package:// URI needs a relative path after it")
        candidates = [Path(rest)]
    else:
        candidates = [root / rest for root in allowed]
    for candidate in candidates:
        if candidate.exists():  # Pinocchio takes the first existing candidate
            resolved = candidate.resolve()
            if not _inside(resolved, allowed):
                raise RobotError(
                    f"mesh '{filename}' resolves to '{resolved}', outside the robot's folders "
                    f"({', '.join(map(str, allowed))}); refused. Keep meshes inside the robot's "
                    "folder, or pass their folder in search_dirs"
                )
            try:  # a FIFO would block the mesh loader, a device feed it forever
                check_regular(resolved, 2**62)
            except FileProblem as exc:
                raise RobotError(
                    f"mesh '{filename}' resolves to '{resolved}', which {exc.reason}"
                ) from None
            return resolved
    outside = [c for c in candidates if not _inside(Path(os.path.normpath(c)), allowed)]
    if outside:
        raise RobotError(
            f"mesh '{filename}' points outside the robot's folders "
            f"({', '.join(map(str, allowed))}); refused"
        )
    raise RobotError(
        f"mesh '{filename}' not found in {', '.join(map(str, allowed))}; add its package folder "
        "to search_dirs or fix the file name"
    )


def _parse_urdf(text: bytes, where: str) -> Any:
    """Parse URDF bytes with defusedxml; RobotError on a DTD, entities or malformed XML."""
    try:
        root = DefusedET.fromstring(
            text, forbid_dtd=True, forbid_entities=True, forbid_external=True
        )
    except DefusedXmlException as exc:
        raise RobotError(
            f"{where}: refused, the XML declares a DTD or entities ({type(exc).__name__}); "
            "a URDF needs neither. Remove the <!DOCTYPE ...> block"
        ) from None
    except ParseError as exc:
        raise RobotError(f"{where}: malformed XML ({exc}); fix the file") from None
    if root.tag != "robot":
        raise RobotError(f"{where}: the root element is <{root.tag}>, a URDF's is <robot>")
    return root


def _check_resources(root: Any, roots: Sequence[Path]) -> tuple[Path, ...]:
    files = []
    for element in root.iter():
        if element.tag in ("mesh", "texture") and "filename" in element.attrib:
            files.append(resolve_resource(element.attrib["filename"], roots))
    return tuple(files)


def geometry_files(root: Any, roots: Sequence[Path]) -> dict[str, tuple[Path, ...]]:
    """The mesh and texture files of each geometry kind of a URDF, resolved.

    Returns:
        ``{"visual": ..., "collision": ...}``: the files named inside ``<visual>`` elements
        (and the textures of top-level materials, which visuals use) and inside
        ``<collision>`` elements, each in document order, without repeats.
    """
    out: dict[str, tuple[Path, ...]] = {}
    for kind in ("visual", "collision"):
        elements = list(root.iter(kind)) + (root.findall("material") if kind == "visual" else [])
        files: dict[Path, None] = {}
        for element in elements:
            for item in element.iter():
                if item.tag in ("mesh", "texture") and "filename" in item.attrib:
                    files[resolve_resource(item.attrib["filename"], roots)] = None
        out[kind] = tuple(files)
    return out


def check_geometry_files(files: Sequence[Path], where: str, kind: str = "visual") -> None:
    """Refuse mesh files Pinocchio and meshcat must not load: see `MAX_MESH_BYTES`.

    Each must be a regular file of at most `MAX_MESH_BYTES`, and together at most
    `MAX_MESHES_BYTES`; checked from the files' status, before any loader opens them.

    Raises:
        RobotError: one line naming the file (or the largest ones), its size and the fixes.
    """
    fix = ("simplify (decimate) the mesh, or plan without the animation (--no-html, or no "
           "export_html call)")
    sizes = {}
    for file in files:
        try:
            sizes[file] = check_regular(file, MAX_MESH_BYTES)
        except FileProblem as exc:
            hint = f"; {fix}" if exc.kind == "large" else ""
            raise RobotError(
                f"{where}: {kind} mesh '{file}' {exc.reason}{hint}"
            ) from None
    total = sum(sizes.values())
    if total > MAX_MESHES_BYTES:
        largest = sorted(sizes, key=sizes.__getitem__, reverse=True)[:3]
        raise RobotError(
            f"{where}: the {kind} meshes take {total / 2**20:.3g} MB together, over the "
            f"{MAX_MESHES_BYTES / 2**20:.3g} MB hstraj loads for the animation (largest: "
            + ", ".join(f"'{f.name}' {sizes[f] / 2**20:.3g} MB" for f in largest)
            + f"); {fix}"
        )


def validate_urdf(
    path: str | os.PathLike[str], package_dirs: Sequence[str | os.PathLike[str]] = ()
) -> tuple[Path, ...]:
    """Check that a URDF file is safe to give to Pinocchio (or to any mesh loader).

    The file is parsed with defusedxml with DTDs and entities forbidden, its root must be
    ``<robot>``, and every ``<mesh>``/``<texture>`` file name must resolve (see
    `resolve_resource`) inside the URDF's folder or one of ``package_dirs``.

    Args:
        path: the URDF file.
        package_dirs: further allowed folders, searched after the URDF's own folder.

    Returns:
        The resolved mesh and texture files, in document order.

    Raises:
        RobotError: no such file, malformed or unsafe XML, or a refused mesh path.
    """
    return _checked_urdf(Path(path), package_dirs)[2]


def _checked_urdf(
    file: Path, package_dirs: Sequence[str | os.PathLike[str]]
) -> tuple[bytes, Any, tuple[Path, ...], list[Path]]:
    """Read and check a URDF once: its bytes, XML root, resource files and search folders."""
    raw = _read_urdf(file)
    root = _parse_urdf(raw, str(file))
    check_model_size(root, str(file))
    roots = _search_roots(file, package_dirs)
    return raw, root, _check_resources(root, roots), roots


def _read_urdf(file: Path) -> bytes:
    try:
        return read_bounded(file, MAX_URDF_BYTES)
    except FileProblem as exc:
        if exc.kind == "missing":
            raise RobotError(f"URDF file '{file}' not found; check the path") from None
        if exc.kind == "folder":
            raise RobotError(f"'{file}' is a folder, not a URDF file") from None
        raise RobotError(f"URDF file '{file}' {exc.reason}") from None


def check_model_size(root: Any, where: str) -> None:
    """Refuse a URDF of more than `MAX_LINKS` links or joints before Pinocchio reads it.

    urdfdom and Pinocchio walk the kinematic tree recursively: a chain of a few thousand
    links overflows the C stack (a segmentation fault, no message) long before memory runs
    out. Real robots have tens of links.
    """
    links = len(root.findall("link"))
    joints = len(root.findall("joint"))
    if max(links, joints) > MAX_LINKS:
        raise RobotError(
            f"{where}: {links} links and {joints} joints; hstraj loads URDFs of at most "
            f"{MAX_LINKS} links (deeper trees crash Pinocchio's parser)"
        )


def _search_roots(file: Path, package_dirs: Sequence[str | os.PathLike[str]]) -> list[Path]:
    roots = [file.resolve().parent]
    for d in package_dirs:
        r = Path(d).resolve()
        if r not in roots:
            roots.append(r)
    return roots


