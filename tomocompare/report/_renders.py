"""3D renderings of both sides (pyvista offscreen), in a forked child so that VTK overlaps the
matplotlib figures."""

from __future__ import annotations

from pathlib import Path

from ._sides import Side, _per_particle

__all__ = ["renders_in_background"]


def _render_side(side: Side, tmp: Path, axis: str, made: list):
    from .. import _render

    if side.table is None or len(side.table) == 0:
        return
    axis = side.named_axis  # each side along its own normal (a tilted one: the axis nearest to it)
    nets = _per_particle(side.result, side.table, "network_labels")
    tilt = _per_particle(side.result, side.table, "tilt_deg")
    fronts = side.fronts_um
    if nets is not None:
        _render.render_particles(side.table, tmp / f"{side.name}_network.png", color_by="network", scalars=nets,
                                 axis=axis, fronts_um=fronts, title=f"{side.label}: networks")
        made.append(f"{side.name}_network.png")
    if tilt is not None:
        _render.render_particles(side.table, tmp / f"{side.name}_tilt.png", color_by="tilt", scalars=tilt,
                                 axis=axis, fronts_um=fronts, title=f"{side.label}: tilt")
        made.append(f"{side.name}_tilt.png")
    if side.volume is not None:
        _render.render_volume(side.volume, tmp / f"{side.name}_volume.png", axis=axis,
                              level=side.options.get("threshold") if not isinstance(
                                  side.options.get("threshold"), str) else None,
                              title=f"{side.label}: stack isosurface")
        made.append(f"{side.name}_volume.png")


def _renders(sides, tmp: Path, axis: str):
    """3D renderings of every side → (file names made, note or None)."""
    made, note = [], None
    for s in sides:
        try:
            _render_side(s, tmp, axis, made)
        except (RuntimeError, OSError, ImportError) as exc:  # no OpenGL context (EGL/OSMesa missing)
            note = (f"3D rendering failed ({type(exc).__name__}: {str(exc).splitlines()[0][:200]}); "
                    "offscreen VTK needs EGL (Debian: libegl1 libegl-mesa0) or OSMesa")
            break
    return made, note


def _render_child(sides, tmp: Path, axis: str, conn):
    try:
        conn.send(_renders(sides, tmp, axis))
    except BaseException as exc:  # noqa: BLE001 — whatever happens, the parent gets an answer
        conn.send(([], f"3D rendering failed ({type(exc).__name__}: {str(exc)[:200]})"))
    finally:
        conn.close()


def renders_in_background(sides, tmp: Path, axis: str):
    """Start the 3D renderings in a forked child, so that VTK overlaps the matplotlib figures.

    The child inherits the sides (nothing is pickled) and sends back the file names it wrote.
    Returns a function that waits for it and gives ``(made, note)``. Without ``fork`` or with one
    core, the renderings run in this process when that function is called.
    """
    import multiprocessing as mp
    import os

    if (os.cpu_count() or 1) < 2 or "fork" not in mp.get_all_start_methods():
        return lambda: _renders(sides, tmp, axis)
    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_render_child, args=(sides, tmp, axis, send), daemon=True)
    proc.start()
    send.close()

    def wait():
        try:
            made, note = recv.recv()
        except EOFError:  # the child died without answering (a crash inside the OpenGL driver)
            made, note = [], "3D rendering process died"
        proc.join()
        if proc.exitcode not in (0, None) and note is None:
            note = f"3D rendering process exited with code {proc.exitcode}"
        return made, note

    return wait

