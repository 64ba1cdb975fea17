"""Pictures of triangle meshes and curve networks, written as PNG files (paper Figures 4-5).

Plain numpy in, matplotlib out; nothing here needs JAX. Meshes are drawn with
``mpl_toolkits.mplot3d``'s :class:`Poly3DCollection`, which already sorts its faces back to front
(by mean projected depth) on every draw, so a separate depth sort would be redundant; the
painter's-algorithm artefacts that remain (faces of similar depth that overlap) are tolerated.

Figures are built from :class:`matplotlib.figure.Figure` directly, not through ``pyplot``, so no
window or global backend state is involved (the PNG is drawn with Agg), and every file is written
atomically: a temporary file beside the target, then ``os.replace`` (``io._atomic``).

    render(path, V, F, ...)             a shaded mesh, or one coloured by per-vertex/face values
    isophotes(V, F, N, light, bands)    per-face isophote stripes, for ``render(values=...)``
    vertex_normals(V, F)                area-weighted unit vertex normals
    render_network(path, points, ...)   the curves of a network, with optional normal arrows
    panel_grid(path, images, ...)       several PNGs combined into one grid figure
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize, to_rgba, to_rgba_array
from matplotlib.figure import Figure
from matplotlib.image import imread
from mpl_toolkits.mplot3d import proj3d
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from .errors import OptionError
from .io import _atomic

__all__ = ["render", "isophotes", "vertex_normals", "render_network", "panel_grid"]

#: colour of a shaded mesh (light steel blue) before the Lambert factor.
SURFACE_COLOR = np.array([0.70, 0.78, 0.90])
#: fraction of the light that reaches faces turned away from it, so they stay readable.
AMBIENT = 0.25
#: width of the curves drawn by :func:`render`, as a fraction of the bounding-box diagonal
#: (about 1.5 points in a default-sized picture).
CURVE_WIDTH = 0.004
#: the most a curve is lifted towards the camera where it runs near the silhouette (see
#: :func:`_curve_lifts`), in curve widths.
MAX_LIFT = 10.0


# -- geometry ----------------------------------------------------------------------------------


def _mesh(V, F):
    """``V`` as float ``(n,3)`` and ``F`` as int ``(m,3)``, checked against each other."""
    V = np.asarray(V, dtype=float)
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3 or not np.isfinite(V).all():
        raise OptionError(f"vertices must be a finite (n,3) array, got shape {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3 or (F.size and not np.issubdtype(F.dtype, np.integer)):
        raise OptionError(f"faces must be an integer (m,3) array, got shape {F.shape}")
    if F.size and (F.min() < 0 or F.max() >= len(V)):
        raise OptionError(f"face indices must lie in [0, {len(V)}), got [{F.min()}, {F.max()}]")
    return V, F.astype(np.int64)


def _unit(X):
    """Rows of ``X`` scaled to unit length; zero rows stay zero (degenerate faces)."""
    X = np.asarray(X, dtype=float)
    length = np.linalg.norm(X, axis=-1, keepdims=True)
    return np.divide(X, length, out=np.zeros_like(X), where=length > 0)


def _face_normals(V, F):
    """Face normals ``(m,3)`` whose length is twice the face area (the area weight)."""
    return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])


def vertex_normals(V, F):
    """Unit vertex normals ``(n,3)`` of the mesh ``V (n,3)``, ``F (m,3)``: the area-weighted sum
    of the normals of the faces around each vertex. Vertices in no face get a zero normal."""
    from .geometry import vertex_normals as area_weighted  # the pipeline's own (refine.py)

    return area_weighted(*_mesh(V, F))


def _direction(elev, azim):
    """Unit vector from the scene centre towards a camera at ``elev``/``azim`` degrees, in the
    convention of :meth:`Axes3D.view_init`."""
    e, a = np.radians(elev), np.radians(azim)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def isophotes(V, F, N=None, light=(0.0, 0.0, 1.0), bands=12):
    """Isophote stripes ``(m,)`` in [0, 1], one value per face, to pass as ``render(values=...)``
    (best with ``cmap="gray"``).

    ``V (n,3)``, ``F (m,3)``; ``N (n,3)`` vertex normals (default :func:`vertex_normals`);
    ``light (3,)`` a direction (normalised here); ``bands`` stripe pairs from the light's pole to
    the opposite pole. Per vertex the value is ``0.5 + 0.5 cos(2 bands θ)`` with ``θ`` the angle
    between the normal and the light, and a face gets the mean of its three vertices.

    A smooth stripe function rather than a binary ``floor(bands n·l) % 2``: a binary pattern
    averaged on faces turns into a staircase at mesh resolution, which hides exactly what
    isophotes are for. The cosine is a smooth function of the normal (a Chebyshev polynomial of
    ``n·l``), so its stripes are as smooth as the normal field: a jump of the normal (a G0 crease)
    breaks them, a jump of curvature (G1 but not G2) kinks them and changes their width across
    the curve. Stripes are evenly spaced in angle, hence evenly spaced on a sphere.
    """
    V, F = _mesh(V, F)
    N = vertex_normals(V, F) if N is None else _unit(N)
    if N.shape != V.shape:
        raise OptionError(f"normals must have the shape of the vertices {V.shape}, got {N.shape}")
    l = _unit(np.asarray(light, dtype=float).reshape(3))
    theta = np.arccos(np.clip(N @ l, -1.0, 1.0))
    return (0.5 + 0.5 * np.cos(2.0 * bands * theta))[F].mean(axis=1)


def _curve_lifts(curves, V, F, eye, base, width):
    """How far to lift each point of ``curves`` (list of ``(k,3)``) towards the camera ``eye``
    so that the depth sort draws its ribbon over the faces it lies on: ``base`` plus, where the
    surface faces the camera at a grazing angle ``θ`` (its normal at the nearest vertex of
    ``V (n,3)``, ``F (m,3)``), ``(width/2) tan θ``, capped at ``MAX_LIFT * width``. Within half a
    ribbon's width of the curve the tangent plane comes that much nearer to the camera, so a
    constant lift let the faces there cut bites out of curves near the silhouette."""
    from scipy.spatial import cKDTree

    N = vertex_normals(V, F)
    tree = cKDTree(V)
    lifts = []
    for c in curves:
        cos = N[tree.query(c)[1]] @ eye
        tan = np.sqrt(np.clip(1 - cos**2, 0, 1)) / np.maximum(cos, 1e-12)
        # back-facing points (cos <= 0) keep the base lift: the surface in front must hide them
        extra = np.where(cos > 0, np.minimum(width / 2 * tan, MAX_LIFT * width), 0.0)
        lifts.append(base + extra)
    return lifts


def _ribbons(curves, eye, width):
    """Triangles ``(t,3,3)``: each segment of the polylines ``curves`` (list of ``(k,3)``) as a
    strip of ``width`` that faces the direction ``eye``."""
    strips = []
    for c in curves:
        a, b = c[:-1], c[1:]
        side = _unit(np.cross(b - a, eye)) * (width / 2)
        strips += [np.stack([a - side, b - side, b + side], axis=1),
                   np.stack([a - side, b + side, a + side], axis=1)]
    return np.concatenate(strips) if strips else np.zeros((0, 3, 3))


# -- figure plumbing ---------------------------------------------------------------------------


def _axes3d(points, view, size, dpi, title):
    """A figure with one 3D axes, axes off, looking from ``view = (elev, azim)``, whose box has
    the proportions of the data so that lengths are equal along x, y and z."""
    fig = Figure(figsize=size, dpi=dpi)
    ax = fig.add_subplot(projection="3d")
    lo, hi = points.min(axis=0), points.max(axis=0)
    # A flat (planar) mesh has a zero range: give it a sliver so the box aspect stays valid.
    extent = np.maximum(hi - lo, 1e-3 * max((hi - lo).max(), 1e-12))
    centre = (lo + hi) / 2
    ax.set_xlim(centre[0] - extent[0] / 2, centre[0] + extent[0] / 2)
    ax.set_ylim(centre[1] - extent[1] / 2, centre[1] + extent[1] / 2)
    ax.set_zlim(centre[2] - extent[2] / 2, centre[2] + extent[2] / 2)
    ax.set_box_aspect(extent)
    # Orthographic: mplot3d's default perspective (90 degree field of view) visibly distorts
    # circles, which these pictures are full of, and the fit below is exact without it.
    ax.set_proj_type("ortho")
    ax.view_init(elev=view[0], azim=view[1])
    # mplot3d sizes the picture so that any view of the whole box fits, which leaves a round
    # object small: zoom so that the projected points fill 90% of the view (projected sizes
    # are proportional to the zoom), and give the axes the whole figure but the title's room.
    x, y, _ = proj3d.proj_transform(*points.T, ax.get_proj())
    half = min(-ax.viewLim.x0, ax.viewLim.x1, -ax.viewLim.y0, ax.viewLim.y1)
    reach = max(np.abs(x).max(), np.abs(y).max(), 1e-6 * half)  # 1e-6: a single point
    ax.set_box_aspect(extent, zoom=0.9 * half / reach)
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=0.92 if title else 0.99)
    ax.set_axis_off()
    if title:
        ax.set_title(title)
    return fig, ax


def _save(fig, path):
    """Write ``fig`` to ``path`` atomically (``io._atomic``, as every writer of the package) and
    return ``path`` as given: the format is the suffix's (PNG without one); a failure leaves the
    target as it was, and a write the system refuses is a FormatError naming ``path``."""
    fmt = Path(path).suffix[1:] or "png"
    _atomic(path, lambda f: fig.savefig(f, dpi=fig.dpi, format=fmt), text=False)
    return path


# -- pictures ----------------------------------------------------------------------------------


def render(path, V, F, *, values=None, cmap="viridis", clim=None, curves=None, title=None,
           colorbar_label=None, colorbar=True, view=(25, -60), light=None, size=(6.0, 5.0),
           dpi=150):
    """Render the mesh ``V (n,3)``, ``F (m,3)`` to the image file ``path`` (``size`` inches at
    ``dpi``, so ``size[1]*dpi`` by ``size[0]*dpi`` pixels) and return ``path``.

    Without ``values`` faces are flat-shaded, two-sided Lambert (``|n·l|``, since open surfaces
    show their back) from the direction ``light (3,)``; ``None`` means a headlight above and to
    the left of the camera, so any ``view`` is lit. With ``values`` of shape ``(n,)`` (per vertex,
    averaged on faces; this reading wins when ``n == m``) or ``(m,)`` (per face), faces take the
    colour of ``cmap`` over ``clim = (lo, hi)`` (default: the finite range of the face values)
    without shading, so colours can be read off the colour bar (labelled ``colorbar_label``).
    NaN values are drawn transparent.

    ``curves``: a list of ``(k,3)`` polylines on the surface, drawn in red (about 1.5 points
    wide) over it where they face the camera and hidden where the surface is in front of them.
    ``colorbar=False`` leaves the colour bar out (isophotes need none). ``view = (elev, azim)``
    in degrees as in :meth:`Axes3D.view_init`.
    """
    V, F = _mesh(V, F)
    fig, ax = _axes3d(V, view, size, dpi, title)
    if values is None:
        l = _unit(_direction(view[0] + 30, view[1] - 40) if light is None else
                  np.asarray(light, dtype=float).reshape(3))
        shade = AMBIENT + (1 - AMBIENT) * np.abs(_unit(_face_normals(V, F)) @ l)
        colors = shade[:, None] * SURFACE_COLOR
    else:
        values = np.asarray(values, dtype=float)
        if values.shape == (len(V),):
            values = values[F].mean(axis=1)
        elif values.shape != (len(F),):
            raise OptionError(f"values must have shape ({len(V)},) per vertex or ({len(F)},) "
                              f"per face, got {values.shape}")
        if clim is None:
            finite = values[np.isfinite(values)]
            clim = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
        lo, hi = clim
        mapper = ScalarMappable(Normalize(lo, hi), colormaps[cmap])
        colors = mapper.to_rgba(values)
        if colorbar:
            fig.colorbar(mapper, ax=ax, shrink=0.7, pad=0.02, label=colorbar_label)
    polygons = V[F]
    curves = [] if curves is None else [np.asarray(c, dtype=float) for c in curves]
    if curves:
        # Curves enter the face list as thin red ribbons, lifted towards the camera by a mean
        # edge length (more near the silhouette, _curve_lifts): the collection's depth sort then
        # draws them over the faces they lie on but hides them behind nearer parts of the
        # surface (a separate line artist can only be all in front or all behind).
        eye = _direction(*view)
        lift = np.linalg.norm(polygons[:, 1] - polygons[:, 0], axis=1).mean()
        width = CURVE_WIDTH * np.linalg.norm(V.max(axis=0) - V.min(axis=0))
        lifts = _curve_lifts(curves, V, F, eye, lift, width)
        ribbons = _ribbons([c + h[:, None] * eye for c, h in zip(curves, lifts)], eye, width)
        polygons = np.concatenate([polygons, ribbons])
        colors = np.concatenate([to_rgba_array(colors), np.tile(to_rgba("red"), (len(ribbons), 1))])
    # Edges in the face colour (1 pixel wide) close the hairline seams that antialiased faces
    # leave between them, through which hidden faces and curves would shine.
    ax.add_collection3d(Poly3DCollection(polygons, facecolors=colors, edgecolors=colors,
                                         linewidths=72 / dpi))
    return _save(fig, path)


def render_network(path, points, curves_indices, normals=None, *, every=4, arrow=0.06,
                   title=None, view=(25, -60), size=(6.0, 5.0), dpi=150):
    """Draw a curve network to ``path`` and return ``path``: ``points (P,3)``, ``curves_indices``
    a list of index arrays into ``points`` (or :class:`~curvejax.network.Curve` objects; a closed
    curve repeats its first index), one colour per curve. With ``normals (P,3)``, a black arrow
    of length ``arrow`` times the bounding-box diagonal every ``every`` samples of each curve.
    """
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise OptionError(f"points must be a (P,3) array, got shape {points.shape}")
    curves = [np.asarray(getattr(c, "indices", c), dtype=np.int64) for c in curves_indices]
    frame = points
    if normals is not None and curves:
        idx = np.unique(np.concatenate([c[::every] for c in curves]))  # a node gets one arrow
        tails = points[idx]
        arrows = _unit(np.asarray(normals, dtype=float)[idx]) * (
            arrow * np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
        frame = np.concatenate([points, tails + arrows])  # the picture must hold the tips
    fig, ax = _axes3d(frame, view, size, dpi, title)
    palette = colormaps["tab10"].colors
    for i, c in enumerate(curves):
        p = points[c]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=palette[i % len(palette)], linewidth=1.5)
    if frame is not points:
        ax.quiver(*tails.T, *arrows.T, color="black", linewidth=0.8, arrow_length_ratio=0.3)
    return _save(fig, path)


def panel_grid(path, images, titles=None, ncols=None, *, dpi=150):
    """Combine the image files ``images`` into one grid figure at ``path`` and return ``path``:
    ``ncols`` columns (default ``min(4, len(images))``), row by row, each panel titled by
    ``titles`` (same length, ``None`` entries for none); a ``None`` image leaves its cell empty.
    Panels keep the pixel size of the first image at ``dpi``, so PNGs rendered at that dpi are
    not resampled."""
    images = list(images)
    if not any(p is not None for p in images):
        raise OptionError("panel_grid needs at least one image")
    if titles is not None and len(titles) != len(images):
        raise OptionError(f"got {len(titles)} titles for {len(images)} images")
    pixels = [None if p is None else imread(str(p)) for p in images]
    ncols = ncols or min(4, len(images))
    nrows = math.ceil(len(images) / ncols)
    h, w = next(p for p in pixels if p is not None).shape[:2]
    title_room = 0.3 if titles is not None else 0.0
    fig = Figure(figsize=(ncols * w / dpi, nrows * (h / dpi + title_room)), dpi=dpi,
                 layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for i, ax in enumerate(axes):
        ax.set_axis_off()
        if i < len(pixels) and pixels[i] is not None:
            ax.imshow(pixels[i])
            if titles is not None and titles[i]:
                ax.set_title(titles[i])
    return _save(fig, path)
