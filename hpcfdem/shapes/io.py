"""Read any grain surface file into a validated :class:`Surface`; write surfaces.

Formats: STL (ASCII and binary), OBJ, PLY, OFF, VTK (legacy), VTU through meshio, and
Garboczi ``anm`` SH coefficient files (``.anm``, ``.dat``; meshed on an icosphere, see
:func:`hpcfdem.shapes.anm.anm_to_surface`). Mesh files carry no unit: ``unit`` is the size
of one file unit in metres (default 1.0; pass 1e-3 for millimetres). Validation (see
:mod:`hpcfdem.shapes.validate`) runs by default and warns when the size looks like a unit
mistake.

Every failure is a :class:`~hpcfdem.errors.GrainFileError` (unreadable, corrupt, truncated)
or :class:`~hpcfdem.errors.MeshError` (readable but invalid), naming the file.

Public
------
MESH_SUFFIXES, ANM_SUFFIXES
read_surface(path, ...) -> Surface
read_surface_with_report(path, ...) -> (Surface, ValidationReport)
write_surface(surface, path, unit=1.0)
read_with_meshio(path, formats) -> meshio.Mesh   (bad input: GrainFileError, never sys.exit)
"""

from __future__ import annotations

import struct
import warnings
from pathlib import Path

import numpy as np

from ..errors import GrainFileError
from .surface import Surface

MESH_SUFFIXES = {".stl": "stl", ".obj": "obj", ".ply": "ply", ".off": "off", ".vtk": "vtk",
                 ".vtu": "vtu"}  # fmt: skip
ANM_SUFFIXES = {".anm", ".dat"}


def _check_binary_stl(path: Path) -> None:
    """Binary STL: the size must be 84 + 50·n_triangles, else the file is truncated."""
    with open(path, "rb") as fh:
        head = fh.read(84)
    if head[:5].lower() == b"solid":
        # Could still be binary with a header starting "solid": decide by the size rule.
        size = path.stat().st_size
        if len(head) == 84:
            n = struct.unpack("<I", head[80:84])[0]
            if 84 + 50 * n == size:
                return
        return  # ASCII: meshio's parser reports truncation
    if len(head) < 84:
        raise GrainFileError(f"{path}: truncated binary STL ({len(head)} bytes, header is 84)")
    n = struct.unpack("<I", head[80:84])[0]
    size = path.stat().st_size
    if size != 84 + 50 * n:
        raise GrainFileError(
            f"{path}: binary STL header announces {n} triangles ({84 + 50 * n} bytes) but the "
            f"file has {size} bytes (truncated or corrupt)"
        )


def _triangles_from_meshio(mesh, path: Path) -> np.ndarray:
    """All surface cells as triangles (quads and polygons fan-split)."""
    tris = []
    for block in mesh.cells:
        data = np.asarray(block.data)
        if block.type == "triangle":
            tris.append(data)
        elif block.type == "quad" or (block.type.startswith("polygon") and data.ndim == 2):
            for k in range(1, data.shape[1] - 1):
                tris.append(data[:, [0, k, k + 1]])
    if not tris:
        kinds = ", ".join(sorted({b.type for b in mesh.cells})) or "none"
        raise GrainFileError(f"{path}: no surface triangles in the file (cell types: {kinds})")
    return np.concatenate(tris).astype(np.int64)


def read_with_meshio(path: Path, formats):
    """The meshio.Mesh in ``path`` from the first of ``formats`` (meshio format names) whose
    reader parses it; else a GrainFileError naming the file and every reader's complaint.

    Each format's own reader is called, never ``meshio.read``: that prints a failed
    reader's error to stdout (which corrupts a benchmark's JSON) and exits the process
    when no reader parses the file.
    """
    import meshio

    errors = []
    for fmt in formats:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return getattr(meshio, fmt).read(str(path))
        except GrainFileError:
            raise
        except Exception as exc:  # meshio raises many types on corrupt input
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            errors.append(f"as {fmt.upper()} ({msg[:120]})")
    raise GrainFileError(f"{path}: cannot parse " + " or ".join(errors))


def _read_mesh_raw(path: Path, fmt: str, unit: float) -> Surface:
    if fmt == "stl":
        _check_binary_stl(path)
    mesh = read_with_meshio(path, [fmt])
    pts = np.asarray(mesh.points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] == 0:
        raise GrainFileError(f"{path}: no vertices in the file")
    if pts.shape[1] == 2:
        raise GrainFileError(f"{path}: 2-D points; a grain surface needs x, y, z")
    pts = pts[:, :3]
    faces = _triangles_from_meshio(mesh, path)
    if faces.min() < 0 or faces.max() >= len(pts):
        raise GrainFileError(
            f"{path}: face refers to vertex {int(faces.max())} but there are {len(pts)} vertices"
            " (corrupt file)"
        )
    return Surface(pts * unit, faces, name=path.stem, source=str(path),
                   meta={"format": fmt, "unit_m": unit})  # fmt: skip


def read_surface_raw(path: str | Path, *, unit: float | None = None, anm_level: int = 4) -> Surface:
    """Read a surface file without validation (vertices in metres)."""
    path = Path(path)
    if not path.exists():
        raise GrainFileError(f"{path}: no such file")
    if path.is_dir():
        raise GrainFileError(f"{path}: is a directory, expected a surface file")
    suffix = path.suffix.lower()
    if suffix in ANM_SUFFIXES:
        from .anm import FILE_UNIT_M, anm_to_surface, read_anm

        _, coeffs = read_anm(path)
        return anm_to_surface(coeffs, level=anm_level, unit=FILE_UNIT_M if unit is None else unit,
                              name=path.stem, source=str(path))  # fmt: skip
    if suffix not in MESH_SUFFIXES:
        known = ", ".join(sorted(set(MESH_SUFFIXES) | ANM_SUFFIXES))
        raise GrainFileError(f"{path}: unknown surface format {suffix!r} (known: {known})")
    if path.stat().st_size == 0:
        raise GrainFileError(f"{path}: empty file")
    return _read_mesh_raw(path, MESH_SUFFIXES[suffix], 1.0 if unit is None else unit)


def read_surface_with_report(path: str | Path, *, unit: float | None = None,
                             anm_level: int = 4, **validate_options):
    """Read and validate; returns ``(surface, report)``.

    ``validate_options`` go to :func:`hpcfdem.shapes.validate.validate_surface`
    (``shells``, ``require_genus0``, ``check_self_intersections``, ...).
    """
    from .validate import validate_surface

    raw = read_surface_raw(path, unit=unit, anm_level=anm_level)
    return validate_surface(raw, **validate_options)


def read_surface(path: str | Path, *, unit: float | None = None, validate: bool = True,
                 anm_level: int = 4, **validate_options) -> Surface:
    """Read a grain surface file into a :class:`Surface` (metres).

    ``unit``: metres per file unit (mesh files default 1.0; anm files default to
    micrometres, :data:`hpcfdem.shapes.anm.FILE_UNIT_M`). With ``validate`` (default) the
    surface is checked and cleaned (:func:`~hpcfdem.shapes.validate.validate_surface`);
    warnings (units, dropped shells) are issued with :func:`warnings.warn` and every
    repair is listed in ``surface.meta["validation"]``.
    """
    if not validate:
        return read_surface_raw(path, unit=unit, anm_level=anm_level)
    surface, report = read_surface_with_report(path, unit=unit, anm_level=anm_level,
                                               **validate_options)  # fmt: skip
    for w in report.warnings:
        warnings.warn(f"{path}: {w}", UserWarning, stacklevel=2)
    return surface


def write_surface(surface: Surface, path: str | Path, *, unit: float = 1.0,
                  binary: bool = True) -> Path:
    """Write ``surface`` to a mesh file chosen by suffix (STL, OBJ, PLY, OFF, VTK, VTU).

    Coordinates are divided by ``unit`` (metres per file unit; 1e-3 writes millimetres).
    STL and PLY are binary unless ``binary=False``.
    """
    import meshio

    path = Path(path)
    fmt = MESH_SUFFIXES.get(path.suffix.lower())
    if fmt is None:
        raise GrainFileError(
            f"{path}: cannot write format {path.suffix!r} (use one of "
            f"{', '.join(sorted(MESH_SUFFIXES))}; SH files are written by the SH module)"
        )
    faces = surface.faces.astype(np.int32) if fmt == "ply" else surface.faces
    mesh = meshio.Mesh(surface.vertices / unit, [("triangle", faces)])
    path.parent.mkdir(parents=True, exist_ok=True)
    kwargs = {}
    if fmt in ("stl", "ply"):
        kwargs["binary"] = binary
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        meshio.write(path, mesh, file_format=fmt, **kwargs)
    return path
