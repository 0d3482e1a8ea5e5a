"""3D renderings with pyvista, offscreen: particle tables as solid bodies, volumes as isosurfaces.

Platelets are drawn as cylinders (discs of ``radius`` and ``thickness``),
cubes as boxes, spheres as spheres, each placed by its centre and full
orientation (quaternion when the table has one, else the shortest rotation
e_z → normal). All bodies of one table are built as a single mesh by
transforming one template per shape with numpy (no per-particle VTK calls), so
a table of thousands of particles renders in about a second.

Offscreen rendering needs no X server: the VTK wheel falls back to EGL
(Mesa ``libEGL``, Debian packages ``libegl1`` + ``libegl-mesa0``) when
``DISPLAY`` is unset. ``render_*`` always create an offscreen plotter.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

import analysis as an

from analysis import InputError, ParticleTable, Volume, atomic_path

__all__ = ["particle_mesh", "render_particles", "render_volume", "network_colour_index"]

#: Number of distinct colours for networks (matplotlib ``tab20``).
N_NETWORK_COLOURS = 20


def _pv():
    os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
    if not os.environ.get("DISPLAY"):  # no X server: go straight to EGL instead of warning about X first
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    pv.OFF_SCREEN = True
    return pv


def _templates(resolution: int):
    """Unit templates (points (P, 3), triangles (F, 3)) per shape, body frame, normal along z."""
    pv = _pv()
    cyl = pv.Cylinder(center=(0, 0, 0), direction=(0, 0, 1), radius=1.0, height=1.0, resolution=resolution,
                      capping=True).triangulate()
    cube = pv.Cube(center=(0, 0, 0), x_length=2.0, y_length=2.0, z_length=2.0).triangulate()
    sphere = pv.Sphere(radius=1.0, theta_resolution=max(8, resolution // 2),
                       phi_resolution=max(6, resolution // 3)).triangulate()
    out = {}
    for name, mesh in (("platelet", cyl), ("cube", cube), ("sphere", sphere)):
        faces = np.asarray(mesh.faces).reshape(-1, 4)[:, 1:]
        out[name] = (np.asarray(mesh.points, dtype=np.float64), faces.astype(np.int64))
    return out


def particle_mesh(table: ParticleTable, *, scalars=None, resolution: int = 24):
    """One triangle mesh holding every particle of ``table``.

    Parameters
    ----------
    table : ParticleTable
        Centres, sizes (µm) and orientations.
    scalars : array_like, shape (N,), optional
        One value per particle, stored as cell data ``"value"`` on all its triangles.
    resolution : int
        Facets around a platelet's rim.

    Returns
    -------
    pyvista.PolyData
        Points in µm (x, y, z); cell data ``"particle"`` (row index) and, when given, ``"value"``.
    """
    pv = _pv()
    n = len(table)
    if scalars is not None:
        scalars = np.asarray(scalars, dtype=np.float64).reshape(-1)
        if scalars.size != n:
            raise InputError(f"{scalars.size} scalars for {n} particles")
    templates = _templates(resolution)
    shape = table["shape"]
    radius, thickness = table["radius"], table["thickness"]
    centres, rot = table.centers_um, table.rotation_matrices
    pts_all, faces_all, rows_all = [], [], []
    offset = 0
    for name, (tp, tf) in templates.items():
        idx = np.nonzero(shape == name)[0]
        if idx.size == 0:
            continue
        r = radius[idx]
        if name == "platelet":
            scale = np.stack([r, r, thickness[idx]], axis=1)
        else:
            scale = np.stack([r, r, r], axis=1)
        body = tp[None, :, :] * scale[:, None, :]                        # (k, P, 3)
        lab = np.einsum("kij,kpj->kpi", rot[idx], body) + centres[idx][:, None, :]
        p = tp.shape[0]
        faces = tf[None, :, :] + (offset + p * np.arange(idx.size))[:, None, None]
        pts_all.append(lab.reshape(-1, 3))
        faces_all.append(faces.reshape(-1, 3))
        rows_all.append(np.repeat(idx, tf.shape[0]))
        offset += p * idx.size
    if not pts_all:
        return pv.PolyData()
    mesh = pv.PolyData.from_regular_faces(np.concatenate(pts_all), np.concatenate(faces_all))
    rows = np.concatenate(rows_all)
    mesh.cell_data["particle"] = rows
    if scalars is not None:
        mesh.cell_data["value"] = scalars[rows]
    return mesh


def network_colour_index(labels) -> np.ndarray:
    """Colour index per particle from network labels: networks ranked by size, largest first.

    Parameters
    ----------
    labels : array_like of int, shape (N,)
        Network id per particle (any integers; negative = no network).

    Returns
    -------
    ndarray of float, shape (N,)
        ``rank % N_NETWORK_COLOURS``; particles without a network get NaN (drawn grey).
    """
    labels = np.asarray(labels).reshape(-1)
    out = np.full(labels.size, np.nan)
    valid = labels >= 0
    if valid.any():
        u, inv, counts = np.unique(labels[valid], return_inverse=True, return_counts=True)
        order = np.argsort(-counts, kind="stable")
        rank = np.empty_like(order)
        rank[order] = np.arange(order.size)
        out[valid] = rank[inv] % N_NETWORK_COLOURS
    return out


def _plotter(window_size):
    pv = _pv()
    plotter = pv.Plotter(off_screen=True, window_size=tuple(int(v) for v in window_size))
    plotter.set_background("white")
    return plotter


def _camera(plotter, axis: str, bounds):
    # Look obliquely at the wall: the wall-normal axis runs left-right on the image.
    x0, x1, y0, y1, z0, z1 = bounds
    c = np.array([(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2])
    size = max(x1 - x0, y1 - y0, z1 - z0)
    views = {"x": (np.array([0.35, -1.0, 0.6]), (0, 0, 1)),
             "y": (np.array([-1.0, 0.35, 0.6]), (0, 0, 1)),
             "z": (np.array([-0.6, 0.35, 1.0]), (0, 1, 0))}
    direction, up = views[axis]
    direction = direction / np.linalg.norm(direction)
    plotter.camera_position = [tuple(c + 2.2 * size * direction), tuple(c), up]
    plotter.reset_camera(bounds=tuple(float(b) for b in bounds))  # fit the box, keep the direction
    plotter.camera.zoom(1.1)


def _save(plotter, path) -> Path:
    path = Path(path)
    try:
        with atomic_path(path) as tmp:  # the temporary name ends in .png: VTK picks the writer by suffix
            plotter.screenshot(str(tmp))
    finally:
        plotter.close()
    return path


def render_particles(table: ParticleTable, path, *, color_by: str = "network", scalars=None,
                     box_um=None, fronts_um=None, axis: str = "x", window_size=(900, 650),
                     title: str | None = None, resolution: int = 24) -> Path:
    """Render a particle table to a PNG, offscreen.

    Parameters
    ----------
    table : ParticleTable
    path : str or Path
        PNG written atomically.
    color_by : {"network", "tilt", "none"}
        ``network``: ``scalars`` are network labels per particle (largest network first in the
        ``tab20`` colours; label < 0 grey). ``tilt``: ``scalars`` are tilts in degrees (0 = parallel
        to the wall), coloured 0–90° with a scale bar. ``none``: one colour.
    scalars : array_like, shape (N,), optional
        Required for ``network`` and ``tilt``.
    box_um : (x0, x1, y0, y1, z0, z1), optional
        Drawn as a wire box; defaults to ``table.meta["box_um"]`` when present.
    fronts_um : (lo, hi), optional
        Ice-front positions along ``axis``, drawn as translucent planes.
    axis : {"x", "y", "z"}
        Wall-normal axis (sets the view).
    window_size : (width, height)
        Pixels.

    Returns
    -------
    Path
    """
    pv = _pv()
    if color_by not in ("network", "tilt", "none"):
        raise InputError(f"color_by must be network, tilt or none, got {color_by!r}")
    if color_by != "none" and scalars is None:
        raise InputError(f"color_by={color_by!r} needs scalars (one per particle)")
    if color_by == "network":
        values = network_colour_index(scalars)
    elif color_by == "tilt":
        values = np.asarray(scalars, dtype=np.float64)
    else:
        values = None
    mesh = particle_mesh(table, scalars=values, resolution=resolution)
    plotter = _plotter(window_size)
    if mesh.n_points:
        if color_by == "network":
            plotter.add_mesh(mesh, scalars="value", cmap="tab20", clim=(0, N_NETWORK_COLOURS - 1),
                             nan_color="lightgrey", show_scalar_bar=False, n_colors=N_NETWORK_COLOURS)
        elif color_by == "tilt":
            plotter.add_mesh(mesh, scalars="value", cmap="viridis", clim=(0, 90), nan_color="lightgrey",
                             scalar_bar_args={"title": "tilt (deg)", "color": "black", "vertical": True})
        else:
            plotter.add_mesh(mesh, color="tan")
    box = box_um if box_um is not None else table.meta.get("box_um")
    if box is None and len(table):
        lo = (table.centers_um - table.bounding_radius_um[:, None]).min(axis=0)
        hi = (table.centers_um + table.bounding_radius_um[:, None]).max(axis=0)
        box = (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])
    if box is not None:
        box = tuple(float(v) for v in box)
        plotter.add_mesh(pv.Box(bounds=box), style="wireframe", color="black", line_width=1)
        if fronts_um is not None:
            k = "xyz".index(axis)
            for f in fronts_um:
                if f is None or not np.isfinite(f):
                    continue
                b = list(box)
                b[2 * k] = b[2 * k + 1] = float(f)
                centre = [(b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2]
                sizes = [b[1] - b[0], b[3] - b[2], b[5] - b[4]]
                others = [s for j, s in enumerate(sizes) if j != k]
                normal = np.eye(3)[k]
                plane = pv.Plane(center=centre, direction=normal, i_size=others[0], j_size=others[1])
                plotter.add_mesh(plane, color="lightblue", opacity=0.35)
        _camera(plotter, axis, box)
    if title:
        plotter.add_text(title, font_size=10, color="black")
    return _save(plotter, path)


def render_volume(volume: Volume, path, *, level=None, max_voxels: int = 160**3, window_size=(900, 650),
                  axis: str = "x", title: str | None = None, color: str = "tan") -> Path:
    """Render the solid of a volume as an isosurface PNG, offscreen.

    Parameters
    ----------
    volume : Volume
        ``fraction`` / ``binary`` (level 0.5; binary: non-zero is solid), ``labels`` (solid = label > 0)
        or ``grayscale`` (level = ImageJ's Otsu threshold, :func:`analysis.threshold_value`, unless given).
    level : float, optional
        Isosurface value in the volume's units.
    max_voxels : int
        Larger volumes are strided down (same physical extent) before contouring.

    Returns
    -------
    Path
    """
    pv = _pv()
    data = np.asarray(volume.data)
    step = max(1, int(np.ceil((data.size / max_voxels) ** (1 / 3))))
    data = data[::step, ::step, ::step]
    if volume.kind == "labels":
        data = (data > 0).astype(np.float32)
        level = 0.5
    elif volume.kind == "binary":  # 0/255 (ImageJ's binary) or 0/1
        data = (data != 0).astype(np.float32)
        level = 0.5 if level is None else level
    elif volume.kind == "fraction":
        data = data.astype(np.float32)
        level = 0.5 if level is None else level
    else:
        if level is None:  # ImageJ's Otsu, the threshold every tool of ours uses
            level = an.threshold_value("otsu", an.stack_histogram(data)) if np.ptp(data) > 0 else float(data.max())
        data = data.astype(np.float32)
    vs = np.asarray(volume.voxel_size_um) * step
    origin = np.asarray(volume.origin_um) + 0.5 * vs
    grid = pv.ImageData(dimensions=data.shape[::-1], spacing=tuple(vs[::-1]), origin=tuple(origin[::-1]))
    grid.point_data["v"] = data.ravel(order="C")
    surface = grid.contour([level], scalars="v")
    plotter = _plotter(window_size)
    if surface.n_points:
        plotter.add_mesh(surface, color=color, smooth_shading=True)
    box = volume.box_um()
    plotter.add_mesh(pv.Box(bounds=box), style="wireframe", color="black", line_width=1)
    _camera(plotter, axis, box)
    if title:
        plotter.add_text(title, font_size=10, color="black")
    return _save(plotter, path)
