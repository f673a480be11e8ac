"""CT voxel stacks to ~1500-triangle grain surfaces (the pipeline of the source study).

Readers: a 3-D ``.npy``, a multi-page TIFF (tifffile), a folder of 2-D slices (``.tif``,
``.tiff``, ``.png``, ``.npy``, sorted by name) or an HDF5 dataset (``file.h5:/path`` or
``dataset=``). Arrays are (z, y, x): slice index first. The voxel size [m] is given by
the user or read from the file by :func:`read_voxel_size` (HDF5 attributes, TIFF
resolution tags).

Pipeline (:func:`ct_pipeline`):

1. 2-D median filter on every z slice (``median_size`` × ``median_size``);
2. binarisation: Otsu's threshold (skimage) unless ``threshold`` is given;
3. labelling of the 26-connected foreground (scipy.ndimage), one surface per label with at
   least ``min_voxels`` voxels; holes inside a label are filled (closed cavities are not
   part of a grain's outer surface);
4. marching cubes (skimage) of the filtered grey values of the label's box at the
   threshold (sub-voxel surface; other labels are masked to background);
5. reduction to ``target_faces`` (default 1500 triangles = 752 vertices for genus 0) by
   quadric edge collapse with ``fast-simplification`` (the maintained pyvista wrapper of
   Sven Forstmann's Fast-Quadric-Mesh-Simplification: fast, C++, stable API, no VTK
   dependency). The result is validated (closed, manifold, genus 0, no self-
   intersection); if a reduction breaks that it is retried with other aggressiveness
   and target counts, then on a smoothed binary mask; a MeshError if nothing works.

Vertex coordinates are (x, y, z) = (k, j, i) · voxel_size + origin, in metres.

Public
------
read_voxels(path, dataset=None) -> (z, y, x) array
read_voxel_size(path, dataset=None) -> (voxel size [m] or None, where it was found)
otsu_threshold(volume) -> float
ct_pipeline(volume, voxel_size, ...) -> list[Surface]
decimate_closed(v, f, target_faces, source) -> (v, f, info)
surfaces_from_ct(path, voxel_size, ...) -> list[Surface]   read + pipeline
export_ct_grains(path, out, voxel_size, fmt, ...) -> manifest  one file per grain
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import GrainFileError, MeshError
from .surface import Surface

SLICE_SUFFIXES = (".tif", ".tiff", ".png", ".npy")


def _check3d(arr, path) -> np.ndarray:
    arr = np.asarray(arr)
    if arr.ndim == 4 and arr.shape[-1] in (3, 4):  # RGB(A) slices: use the mean
        arr = arr[..., :3].mean(axis=-1)
    if arr.ndim != 3:
        raise GrainFileError(f"{path}: expected a 3-D voxel stack, got shape {arr.shape}")
    if min(arr.shape) < 2:
        raise GrainFileError(f"{path}: voxel stack {arr.shape} is too thin to hold a grain")
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise GrainFileError(f"{path}: voxel values must be real numbers, got {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
        raise GrainFileError(f"{path}: voxel stack contains NaN or infinite values")
    return arr


def _read_slice(p: Path) -> np.ndarray:
    suf = p.suffix.lower()
    if suf == ".npy":
        return np.load(p, allow_pickle=False)
    if suf in (".tif", ".tiff"):
        import tifffile

        return tifffile.imread(p)
    from skimage.io import imread

    return imread(p)


def _split_dataset(path: str | Path, dataset: str | None) -> tuple[Path, str | None]:
    """``FILE.h5:/name`` -> (FILE.h5, /name) unless a file of that full name exists;
    GrainFileError if the file is not there."""
    spath = str(path)
    if dataset is None and ":" in spath and not Path(spath).exists():
        spath, dataset = spath.rsplit(":", 1)
    p = Path(spath)
    if not p.exists():
        raise GrainFileError(f"{p}: no such file or directory (give a .tif/.tiff stack, a "
                             "folder of 2-D slices, a .npy or an .h5/.hdf5 file)")
    return p, dataset


def _h5_dataset_name(h, p: Path, dataset: str | None) -> str:
    """The 3-D dataset of the open HDF5 file ``h``: ``dataset`` or the only 3-D one."""
    import h5py

    if dataset is None:
        found = []
        h.visititems(
            lambda n, o: found.append(n) if isinstance(o, h5py.Dataset) and o.ndim == 3 else None
        )
        if len(found) != 1:
            raise GrainFileError(
                f"{p}: {len(found)} 3-D datasets ({', '.join(found[:5])}); name one "
                "with dataset= or FILE.h5:/name"
            )
        dataset = found[0]
    if dataset not in h:
        raise GrainFileError(f"{p}: no dataset {dataset!r}")
    return dataset


def read_voxels(path: str | Path, dataset: str | None = None) -> np.ndarray:
    """Read a CT voxel stack into a (z, y, x) array.

    ``path``: ``.npy`` (3-D), ``.tif``/``.tiff`` (multi-page), a directory of 2-D slices
    (sorted by file name, all the same shape) or ``.h5``/``.hdf5`` (``dataset`` names the
    3-D dataset; ``file.h5:/group/name`` works too; if omitted the only 3-D dataset is used).
    Every failure is a GrainFileError naming the file.
    """
    p, dataset = _split_dataset(path, dataset)
    try:
        if p.is_dir():
            files = sorted(q for q in p.iterdir() if q.suffix.lower() in SLICE_SUFFIXES)
            if not files:
                raise GrainFileError(f"{p}: no slice files ({', '.join(SLICE_SUFFIXES)})")
            slices = []
            for q in files:
                try:
                    s = _read_slice(q)
                except Exception as exc:
                    raise GrainFileError(f"{q}: unreadable slice ({exc})") from None
                if s.ndim == 3 and s.shape[-1] in (3, 4):
                    s = s[..., :3].mean(axis=-1)
                if s.ndim != 2:
                    raise GrainFileError(f"{q}: expected a 2-D slice, got shape {s.shape}")
                if slices and s.shape != slices[0].shape:
                    raise GrainFileError(
                        f"{q}: slice shape {s.shape} differs from {files[0].name} "
                        f"{slices[0].shape}"
                    )
                slices.append(s)
            return _check3d(np.stack(slices), p)
        suf = p.suffix.lower()
        if suf == ".npy":
            return _check3d(np.load(p, allow_pickle=False), p)
        if suf in (".tif", ".tiff"):
            import tifffile

            return _check3d(tifffile.imread(p), p)
        if suf in (".h5", ".hdf5", ".hdf"):
            import h5py

            with h5py.File(p, "r") as h:
                dataset = _h5_dataset_name(h, p, dataset)
                return _check3d(h[dataset][()], f"{p}:{dataset}")
    except GrainFileError:
        raise
    except Exception as exc:
        msg = f"{type(exc).__name__}: {exc}"
        raise GrainFileError(f"{p}: cannot read voxel stack ({msg[:160]})") from None
    raise GrainFileError(f"{p}: unknown voxel stack format {p.suffix!r} (npy, tif, h5, folder)")


# HDF5 attributes holding the voxel edge, looked up on the dataset, then on its groups up
# to the root; the value is a scalar or (z, y, x) edges; the second item is the unit [m].
H5_VOXEL_ATTRS = (("voxel_size", 1.0), ("voxel_size_m", 1.0), ("element_size_um", 1e-6),
                  ("voxel_size_um", 1e-6), ("pixel_size_um", 1e-6))  # fmt: skip
# ImageJ "unit" strings -> metres
_IMAGEJ_UNITS = {"m": 1.0, "meter": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "micron": 1e-6,
                 "\u00b5m": 1e-6, "\u03bcm": 1e-6, "nm": 1e-9}  # fmt: skip


def _isotropic(edges, where: str) -> float:
    """One edge [m] from a scalar or (z, y, x) edges; anisotropic voxels are an error."""
    e = np.atleast_1d(np.asarray(edges, dtype=float)).reshape(-1)
    if e.size == 0 or not np.isfinite(e).all() or not (e > 0).all():
        raise GrainFileError(f"{where}: voxel size {e.tolist()} is not a positive number")
    if np.ptp(e) > 1e-6 * e.max():
        raise GrainFileError(f"{where}: anisotropic voxels {e.tolist()} m (z, y, x); the CT "
                             "pipeline needs cubic voxels: resample the stack")  # fmt: skip
    return float(e[0])


def _tiff_voxel_size(p: Path) -> tuple[float | None, str]:
    """Voxel edge [m] from a TIFF's first page: ImageJ ``unit`` + XResolution (and the
    ``spacing`` between slices), else XResolution with ResolutionUnit inch or centimetre."""
    import tifffile

    with tifffile.TiffFile(p) as tif:
        tags = tif.pages[0].tags
        if "XResolution" not in tags:
            return None, ""
        num, den = tags["XResolution"].value
        ynum, yden = tags["YResolution"].value if "YResolution" in tags else (num, den)
        if not num or not ynum:
            return None, ""
        ij = tif.imagej_metadata or {}
        unit = str(ij.get("unit", "")).strip().lower()
        if unit in _IMAGEJ_UNITS:
            scale = _IMAGEJ_UNITS[unit]
            where = f"{p}: ImageJ unit {unit!r} and XResolution"
        else:
            res_unit = int(tags["ResolutionUnit"].value) if "ResolutionUnit" in tags else 2
            # 1 = no absolute unit (the TIFF default of many writers): not a length
            scale = {2: 0.0254, 3: 0.01}.get(res_unit)
            if scale is None:
                return None, ""
            where = f"{p}: XResolution / ResolutionUnit"
        edges = [den / num * scale, yden / ynum * scale]
        if "spacing" in ij and unit in _IMAGEJ_UNITS:
            edges.append(float(ij["spacing"]) * scale)
        return _isotropic(edges, p), where


def read_voxel_size(path: str | Path, dataset: str | None = None) -> tuple[float | None, str]:
    """The voxel edge [m] a CT stack carries, or ``(None, "")`` if it carries none.

    HDF5: the first of the attributes ``voxel_size``, ``voxel_size_m`` (metres),
    ``element_size_um``, ``voxel_size_um``, ``pixel_size_um`` (micrometres) found on the
    dataset, then on its parent groups up to the root; scalar or (z, y, x) edges.
    TIFF (a ``.tif``/``.tiff`` file, or the first TIFF slice of a folder): ImageJ metadata
    (``unit`` with XResolution / YResolution and the slice ``spacing``) or XResolution with
    ResolutionUnit inch or centimetre. ``.npy`` carries none. Returns (edge [m], a
    description of where it was found). Anisotropic voxels raise GrainFileError.
    """
    p, dataset = _split_dataset(path, dataset)
    try:
        if p.is_dir():
            tifs = sorted(q for q in p.iterdir() if q.suffix.lower() in (".tif", ".tiff"))
            return _tiff_voxel_size(tifs[0]) if tifs else (None, "")
        suf = p.suffix.lower()
        if suf in (".tif", ".tiff"):
            return _tiff_voxel_size(p)
        if suf in (".h5", ".hdf5", ".hdf"):
            import h5py

            with h5py.File(p, "r") as h:
                name = _h5_dataset_name(h, p, dataset)
                obj = h[name]
                while True:
                    for attr, unit in H5_VOXEL_ATTRS:
                        if attr in obj.attrs:
                            where = f"{p}:{obj.name} attribute {attr!r}"
                            return _isotropic(np.asarray(obj.attrs[attr]) * unit, where), where
                    if obj.name == "/":
                        return None, ""
                    obj = obj.parent
    except GrainFileError:
        raise
    except Exception as exc:
        msg = f"{type(exc).__name__}: {exc}"
        raise GrainFileError(f"{p}: cannot read the voxel size ({msg[:160]})") from None
    return None, ""


def otsu_threshold(volume: np.ndarray) -> float:
    """Otsu's threshold of the grey values (skimage.filters.threshold_otsu, 256 bins)."""
    from skimage.filters import threshold_otsu

    return float(threshold_otsu(np.asarray(volume, np.float32)))


def median_filter_slices(volume: np.ndarray, size: int = 3) -> np.ndarray:
    """2-D median filter (size × size) on every z slice, float32 result."""
    from scipy.ndimage import median_filter

    vol = np.asarray(volume, np.float32)
    if size <= 1:
        return vol
    return median_filter(vol, size=(1, size, size), mode="nearest")


def _check_closed(v, f, source):
    from .validate import validate_surface

    s, rep = validate_surface(Surface(v, f, source=source), shells="largest")
    return s, rep


def decimate_closed(v: np.ndarray, f: np.ndarray, target_faces: int = 1500,
                    source: str = "") -> tuple[np.ndarray, np.ndarray, dict]:
    """Reduce a closed genus-0 mesh to about ``target_faces`` triangles, keeping it valid.

    Quadric edge collapse (fast_simplification.simplify) with aggressiveness 7, then 4,
    10, 2 and slightly different targets; the first result that passes
    :func:`~hpcfdem.shapes.validate.validate_surface` (closed, manifold, one shell, genus 0,
    no self-intersection) is returned with ``info`` = {attempts, agg, faces}.
    Raises MeshError if none does.
    """
    import fast_simplification

    v = np.ascontiguousarray(v, np.float64)
    f = np.ascontiguousarray(f, np.int64)
    if len(f) <= target_faces:
        s, _ = _check_closed(v, f, source)
        return s.vertices, s.faces, {"attempts": 0, "agg": None, "faces": s.n_faces}
    last = ""
    attempts = 0
    for target in (target_faces, target_faces + 40, target_faces - 40):
        for agg in (7.0, 4.0, 10.0, 2.0):
            attempts += 1
            try:
                pv, pf = fast_simplification.simplify(v, f, target_count=target, agg=agg)
                s, rep = _check_closed(pv, pf, source)
            except MeshError as exc:
                last = str(exc)
                continue
            if rep.n_shells != 1:
                last = f"{rep.n_shells} shells"
                continue
            return s.vertices, s.faces, {"attempts": attempts, "agg": agg, "faces": s.n_faces}
    raise MeshError(f"{source}: decimation to {target_faces} triangles never gave a closed "
                    f"manifold genus-0 surface (last problem: {last})")  # fmt: skip


def _mc_surface(region: np.ndarray, level: float, voxel_size: float, origin: np.ndarray):
    """Marching cubes of a (z, y, x) grey region; (x, y, z) vertices, outward faces."""
    from skimage.measure import marching_cubes

    # allow_degenerate=True: dropping zero-area triangles without merging their vertices
    # would open holes; validate_surface merges and collapses them instead.
    verts, faces, _, _ = marching_cubes(region, level=level, spacing=(voxel_size,) * 3,
                                        allow_degenerate=True)  # fmt: skip
    xyz = verts[:, ::-1] + origin
    faces = faces.astype(np.int64)
    # skimage orients normals toward decreasing values (outward for a bright grain) in
    # (z, y, x); reversing the axes is a reflection, so the faces are reversed too.
    return xyz, faces[:, ::-1].copy()


def ct_pipeline(
    volume: np.ndarray,
    voxel_size: float,
    *,
    threshold: float | None = None,
    median_size: int = 3,
    target_faces: int = 1500,
    min_voxels: int = 100,
    origin=(0.0, 0.0, 0.0),
    name: str = "grain",
    source: str = "",
    max_grains: int | None = None,
    failures: list | None = None,
) -> list[Surface]:
    """Grain surfaces from a (z, y, x) CT grey-value stack (see the module docstring).

    ``voxel_size`` [m]; ``origin`` [m] is the position of voxel (0, 0, 0)'s centre, (x, y, z).
    Returns one validated Surface per label, largest first, named ``name`` (``name-k`` if
    several), with ``meta`` holding the threshold, voxel size, label size, marching-cubes
    and final triangle counts. Raises MeshError if no grain is found, and if a label gives
    no valid surface unless ``failures`` is a list: that label is then skipped and
    ``{"label", "voxels", "error"}`` appended to it.
    """
    from scipy import ndimage

    if not voxel_size > 0:
        raise MeshError(f"{source or name}: voxel size must be positive, got {voxel_size}")
    src = source or name
    vol = _check3d(volume, src)
    filt = median_filter_slices(vol, median_size)
    thr = otsu_threshold(filt) if threshold is None else float(threshold)
    fg = filt > thr
    labels, nlab = ndimage.label(fg, structure=np.ones((3, 3, 3), bool))
    if nlab == 0:
        raise MeshError(f"{src}: no voxel above the threshold {thr:g}; no grain found "
                        "(give a lower threshold)")  # fmt: skip
    sizes = np.bincount(labels.reshape(-1))[1:]
    order = np.argsort(-sizes)
    keep = [int(k) + 1 for k in order if sizes[k] >= min_voxels]
    if max_grains is not None:
        keep = keep[:max_grains]
    if not keep:
        raise MeshError(f"{src}: largest label has {int(sizes.max())} voxels < min_voxels "
                        f"{min_voxels}; no grain found (give a smaller min_voxels)")  # fmt: skip
    boxes = ndimage.find_objects(labels)
    low = float(filt.min())
    high = float(filt.max())
    origin = np.asarray(origin, float)
    out = []
    for rank, lab in enumerate(keep):
        sl = boxes[lab - 1]
        pad = 2
        lo = [max(s.start - pad, 0) for s in sl]
        hi = [min(s.stop + pad, n) for s, n in zip(sl, vol.shape, strict=True)]
        box = tuple(slice(a, b) for a, b in zip(lo, hi, strict=True))
        mask = labels[box] == lab
        filled = ndimage.binary_fill_holes(mask)
        # only other labels are masked to background: this label's own sub-threshold
        # neighbours keep their grey values, so the iso-surface sits at the true sub-voxel
        # crossing (masking them too pulled it inward, ~5 % of volume at r = 7 voxels)
        region = np.where(mask | (labels[box] == 0), filt[box], low)
        region[filled & ~mask] = high
        region = np.pad(region, 1, constant_values=low)  # closed at the stack's border
        org = origin + (np.array(lo[::-1], float) - 1.0) * voxel_size
        gname = name if len(keep) == 1 else f"{name}-{rank}"
        tried = []
        result = None
        for variant in ("grey", "smoothed-mask"):
            if variant == "grey":
                img, level = region, thr
            else:
                m2 = np.pad(filled, 1).astype(np.float32)
                img, level = ndimage.gaussian_filter(m2, 1.0), 0.5
            try:
                v, f = _mc_surface(img, level, voxel_size, org)
                n_mc = len(f)
                from .validate import validate_surface

                clean, _ = validate_surface(Surface(v, f, source=f"{src} [{gname}]"),
                                            check_self_intersections=False)  # fmt: skip
                v, f = clean.vertices, clean.faces
                v, f, info = decimate_closed(v, f, target_faces, f"{src} [{gname}]")
                result = (v, f, info, n_mc, variant)
                break
            except MeshError as exc:
                tried.append(f"{variant}: {exc}")
        if result is None:
            msg = f"{src}: label {lab} gave no valid surface ({' | '.join(tried)})"
            if failures is None:
                raise MeshError(msg)
            failures.append({"label": lab, "voxels": int(sizes[lab - 1]), "error": msg})
            continue
        v, f, info, n_mc, variant = result
        meta = {"kind": "ct", "voxel_size_m": float(voxel_size), "threshold": thr, "label": lab,
                "median_size": median_size, "label_voxels": int(sizes[lab - 1]),
                "marching_cubes_faces": int(n_mc), "surface_from": variant,
                "decimation": info}  # fmt: skip
        out.append(Surface(v, f, name=gname, source=src, meta=meta))
    return out


def surfaces_from_ct(path: str | Path, voxel_size: float, *, dataset: str | None = None,
                     **options) -> list[Surface]:
    """Read a CT stack (:func:`read_voxels`) and run :func:`ct_pipeline` on it.

    ``voxel_size`` [m] is the user's; ``options`` go to :func:`ct_pipeline` (threshold,
    median_size, target_faces, min_voxels, origin, max_grains, failures). Surfaces are named after
    the file (``stem`` or ``stem-k``).
    """
    vol = read_voxels(path, dataset=dataset)
    name = Path(str(path).split(":")[0]).stem
    return ct_pipeline(vol, voxel_size, name=options.pop("name", name), source=str(path),
                       **options)  # fmt: skip


CT_FORMATS = ("stl", "ply", "obj")


def export_ct_grains(path: str | Path, out: str | Path, voxel_size: float, *,
                     dataset: str | None = None, fmt: str = "stl",
                     voxel_size_from: str = "given", **options) -> dict:  # fmt: skip
    """Write one surface file per labelled grain of a CT stack, and ``manifest.json``.

    ``path``: a stack :func:`read_voxels` reads; ``voxel_size`` [m]; ``fmt``: stl, ply or
    obj (coordinates in metres); ``voxel_size_from`` is recorded in the manifest (where the
    voxel size came from); ``options`` go to :func:`ct_pipeline` (threshold,
    median_size, target_faces, min_voxels, max_grains, origin). The grains, largest first,
    are written to ``out/grain_0001.<fmt>``, ... A label whose surface cannot be made
    closed and genus 0 is left out and listed under ``failed``. Every written surface is
    checked as written by :func:`~hpcfdem.shapes.validate.surface_defects`; an invalid one
    stays written but has ``valid: false`` and its ``defects``.

    Returns the manifest (also written to ``out/manifest.json``): ``stack``,
    ``voxel_size_m``, ``voxel_size_from``, ``threshold``, ``format``, ``grains`` (each:
    ``file``, ``label``, ``voxels``, ``voxel_volume_m3`` = voxels · voxel_size³,
    ``volume_m3`` (enclosed by the surface), ``equivalent_diameter_m``, ``n_vertices``,
    ``n_faces``, ``valid``, ``defects``), ``n_grains``, ``n_invalid``, ``failed``,
    ``manifest`` (its path).
    """
    import json

    from .io import write_surface
    from .surface import equivalent_diameter
    from .validate import surface_defects

    if fmt not in CT_FORMATS:
        raise GrainFileError(f"{out}: cannot write CT grains as {fmt!r} (use one of "
                             f"{', '.join(CT_FORMATS)})")  # fmt: skip
    failed: list = []
    surfaces = surfaces_from_ct(path, voxel_size, dataset=dataset, failures=failed, **options)
    if not surfaces:
        raise MeshError(f"{path}: none of the {len(failed)} labels gave a valid surface "
                        f"(first: {failed[0]['error']})")  # fmt: skip
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    grains = []
    for k, s in enumerate(surfaces, start=1):
        file = outdir / f"grain_{k:04d}.{fmt}"
        write_surface(s, file)
        check = surface_defects(s.vertices, s.faces)
        n_vox = int(s.meta["label_voxels"])
        grains.append({"file": file.name, "label": int(s.meta["label"]), "voxels": n_vox,
                       "voxel_volume_m3": n_vox * float(voxel_size) ** 3,
                       "volume_m3": s.volume,
                       "equivalent_diameter_m": equivalent_diameter(s.volume),
                       "n_vertices": s.n_vertices, "n_faces": s.n_faces,
                       "valid": bool(check["valid"]), "defects": check["defects"]})  # fmt: skip
    manifest = {"stack": str(path), "voxel_size_m": float(voxel_size),
                "voxel_size_from": voxel_size_from,
                "threshold": float(surfaces[0].meta["threshold"]), "format": fmt,
                "grains": grains, "n_grains": len(grains),
                "n_invalid": sum(not g["valid"] for g in grains), "failed": failed,
                "manifest": str(outdir / "manifest.json")}  # fmt: skip
    (outdir / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    return manifest
