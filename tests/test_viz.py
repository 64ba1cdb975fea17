"""Mesh and curve-network pictures (curvejax.viz): checked on the pixels of the PNGs they write."""

import os

import numpy as np
import pytest
from matplotlib import colormaps
from matplotlib.figure import Figure
from matplotlib.image import imread, imsave

from curvejax import viz
from curvejax.errors import OptionError

gp = pytest.importorskip("gpytoolbox")

SIZE, DPI = (4.0, 3.0), 50  # small pictures keep the tests fast: 200 x 150 pixels


@pytest.fixture(scope="module")
def sphere():
    return gp.icosphere(3)


def rgb(path):
    image = imread(str(path))
    assert image.ndim == 3 and image.shape[2] in (3, 4)
    return image[..., :3]


def drawn(image):
    """Mask of the pixels that are not (nearly) the white background."""
    return np.abs(image - 1.0).max(axis=-1) > 0.1


def near(image, color, tol=0.12):
    """Mask of the pixels within ``tol`` (RGB distance) of ``color``."""
    return np.linalg.norm(image - np.asarray(color)[:3], axis=-1) < tol


def test_render_shaded_sphere(tmp_path, sphere):
    V, F = sphere
    path = tmp_path / "shaded.png"
    assert viz.render(path, V, F, size=SIZE, dpi=DPI) == path
    image = rgb(path)
    assert image.shape == (SIZE[1] * DPI, SIZE[0] * DPI, 3)
    assert image.std() > 0.1  # not blank
    mask = drawn(image)
    h, w = mask.shape
    assert mask[h // 2, w // 2] and not mask[0, 0] and not mask[-1, -1]  # centred, with margins
    # Lambert shading: the sphere shows a range of brightness, not one flat colour.
    brightness = image[mask].mean(axis=-1)
    assert np.percentile(brightness, 95) - np.percentile(brightness, 5) > 0.2
    # Equal aspect: a sphere covers about as many rows as columns.
    rows, cols = np.nonzero(mask)
    assert np.ptp(rows) == pytest.approx(np.ptp(cols), rel=0.05)
    assert sorted(os.listdir(tmp_path)) == ["shaded.png"]  # no temporary file left behind
    umask = os.umask(0)
    os.umask(umask)
    assert os.stat(path).st_mode & 0o777 == 0o666 & ~umask


def viridis_value(pixels):
    """Invert viridis: the value in [0, 1] of the nearest of 256 colour-map samples."""
    samples = colormaps["viridis"](np.linspace(0, 1, 256))[:, :3]
    d = np.linalg.norm(pixels[:, None, :] - samples[None], axis=-1)
    return d.argmin(axis=1) / 255


@pytest.mark.parametrize("per", ["vertex", "face"])
def test_render_values_follow_viridis(tmp_path, sphere, per):
    V, F = sphere
    values = V[:, 2] if per == "vertex" else V[F, 2].mean(axis=1)
    path = viz.render(tmp_path / "z.png", V, F, values=values, clim=(-1, 1), colorbar=False,
                      size=SIZE, dpi=DPI)
    image = rgb(path)
    rows = np.nonzero(drawn(image).any(axis=1))[0]
    top, bottom = rows.min(), rows.max()
    quarter = (bottom - top) // 4
    # Seen from 25 degrees above the equator, the top quarter of the disc has z > 0.45 and
    # the bottom quarter z < -0.08: colours near viridis(+1) (yellow) above, (-1) (purple) below.
    upper = image[top:top + quarter][drawn(image[top:top + quarter])]
    lower = image[bottom - quarter:bottom + 1][drawn(image[bottom - quarter:bottom + 1])]
    assert np.median(viridis_value(upper)) > 0.7
    assert np.median(viridis_value(lower)) < 0.45
    yellow, purple = colormaps["viridis"](1.0)[:3], colormaps["viridis"](0.0)[:3]
    closer = np.linalg.norm(upper - yellow, axis=1) < np.linalg.norm(upper - purple, axis=1)
    assert closer.mean() > 0.95


def test_render_colorbar_spans_the_colormap(tmp_path, sphere):
    V, F = sphere
    image = rgb(viz.render(tmp_path / "bar.png", V, F, values=V[:, 2], colorbar_label="z",
                           size=SIZE, dpi=2 * DPI))  # the bar is thin: twice the resolution
    right = image[:, int(0.75 * image.shape[1]):]  # the colour bar, right of the sphere
    for end in (0.0, 1.0):
        assert near(right, colormaps["viridis"](end), tol=0.08).sum() > 20


def test_render_rejects_values_of_the_wrong_length(tmp_path, sphere):
    V, F = sphere
    with pytest.raises(OptionError, match="per vertex"):
        viz.render(tmp_path / "bad.png", V, F, values=np.zeros(len(V) + 1))
    assert not (tmp_path / "bad.png").exists()


def loop(center, radius, n=60):
    """A circle of ``radius`` on the unit sphere around the unit direction ``center``."""
    center = np.asarray(center, dtype=float)
    a = np.cross(center, [0.0, 0.0, 1.0] if abs(center[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(center, a)
    t = np.linspace(0, 2 * np.pi, n)[:, None]
    return np.sqrt(1 - radius**2) * center + radius * (np.cos(t) * a + np.sin(t) * b)


def test_render_curves_are_hidden_behind_the_surface(tmp_path, sphere):
    V, F = sphere
    e, a = np.radians(25), np.radians(-60)  # the default view (elev, azim), towards the camera
    eye = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    red = (1.0, 0.0, 0.0)
    front = rgb(viz.render(tmp_path / "front.png", V, F, curves=[loop(eye, 0.5)],
                           size=SIZE, dpi=DPI))
    back = rgb(viz.render(tmp_path / "back.png", V, F, curves=[loop(-eye, 0.5)],
                          size=SIZE, dpi=DPI))
    assert near(front, red, tol=0.3).sum() > 50
    assert near(back, red, tol=0.5).sum() == 0


def test_render_flat_mesh(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    image = rgb(viz.render(tmp_path / "flat.png", V, F, size=SIZE, dpi=DPI))
    assert drawn(image).mean() > 0.05


def test_render_40k_faces(tmp_path):
    V, F = gp.torus(200, 100, R=4.0, r=2.0)
    assert len(F) == 40000
    image = rgb(viz.render(tmp_path / "torus.png", V, F, values=viz.isophotes(V, F), cmap="gray"))
    assert drawn(image).mean() > 0.05


@pytest.mark.parametrize("existing", [False, True])
def test_failed_render_leaves_no_file(tmp_path, sphere, monkeypatch, existing):
    V, F = sphere
    path = tmp_path / "mesh.png"
    if existing:
        path.write_bytes(b"old picture")

    def broken_savefig(self, fname, **kwargs):
        fname.write(b"\x89PNG partial")  # a partial file, as a crash in the middle would leave
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(Figure, "savefig", broken_savefig)
    with pytest.raises(RuntimeError, match="disk on fire"):
        viz.render(path, V, F, size=SIZE, dpi=DPI)
    assert sorted(os.listdir(tmp_path)) == (["mesh.png"] if existing else [])
    if existing:
        assert path.read_bytes() == b"old picture"


def uv_sphere_points(rings=25, per_ring=40):
    """Points on the unit sphere in rings of exactly equal z, and each point's ring."""
    theta = np.repeat(np.linspace(0, np.pi, rings), per_ring)
    phi = np.tile(np.linspace(0, 2 * np.pi, per_ring, endpoint=False), rings)
    V = np.c_[np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)]
    return V, np.repeat(np.arange(rings), per_ring)


def test_isophotes_depend_only_on_the_angle_to_the_light():
    V, ring = uv_sphere_points()
    N = V / np.linalg.norm(V, axis=1, keepdims=True)
    # Degenerate faces (i, i, i): the per-face values are then exactly the per-vertex ones.
    F = np.repeat(np.arange(len(V))[:, None], 3, axis=1)
    values = viz.isophotes(V, F, N=N, light=(0, 0, 1), bands=6)
    assert values.shape == (len(F),)
    for r in np.unique(ring):
        assert np.ptp(values[ring == r]) < 1e-12  # equal z, equal value
    assert values.min() < 0.05 and values.max() > 0.95  # both kinds of stripe
    assert np.all((values >= 0) & (values <= 1))
    np.testing.assert_allclose(values, 0.5 + 0.5 * np.cos(12 * np.arccos(np.clip(V[:, 2], -1, 1))),
                               atol=1e-9)
    # The light is a direction: its length does not matter.
    np.testing.assert_allclose(viz.isophotes(V, F, N=N, light=(0, 0, 5), bands=6), values)


def test_isophotes_of_a_mesh_average_vertex_stripes_on_faces(sphere):
    V, F = sphere
    values = viz.isophotes(V, F, bands=4)  # normals from the mesh
    assert values.shape == (len(F),)
    z = (V / np.linalg.norm(V, axis=1, keepdims=True))[:, 2]
    expected = (0.5 + 0.5 * np.cos(8 * np.arccos(z)))[F].mean(axis=1)
    np.testing.assert_allclose(values, expected, atol=0.1)  # mesh normals are ~1 degree off


def test_vertex_normals_of_an_icosphere():
    errors = []
    for level in (3, 4):
        V, F = gp.icosphere(level)
        N = viz.vertex_normals(V, F)
        U = V / np.linalg.norm(V, axis=1, keepdims=True)
        np.testing.assert_allclose(np.linalg.norm(N, axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(N[:12], U[:12], atol=1e-12)  # the icosahedron's corners
        errors.append(np.linalg.norm(N - U, axis=1).max())
    assert errors[1] < 1e-2
    assert errors[0] / errors[1] > 1.7  # first-order: halves with the edge length


def test_panel_grid_places_images_row_by_row(tmp_path):
    colors = [(1, 0, 0), (0, 1, 0), (0, 0, 1)]
    paths = []
    for i, c in enumerate(colors):
        paths.append(tmp_path / f"{i}.png")
        imsave(paths[-1], np.broadcast_to(np.array(c, dtype=float), (100, 100, 3)).copy())
    out = viz.panel_grid(tmp_path / "grid.png", paths, titles=["r", "g", None], ncols=2, dpi=50)
    image = rgb(out)
    h, w = image.shape[:2]
    assert w == 200 and 200 <= h <= 240  # 2 x 2 panels of 100 pixels, plus room for titles
    quadrants = {"tl": image[: h // 2, : w // 2], "tr": image[: h // 2, w // 2:],
                 "bl": image[h // 2:, : w // 2], "br": image[h // 2:, w // 2:]}
    for name, c in zip(("tl", "tr", "bl"), colors):
        assert near(quadrants[name], c).mean() > 0.5, name
    assert not drawn(quadrants["br"]).any()  # the unused fourth panel stays empty
    with pytest.raises(OptionError):
        viz.panel_grid(tmp_path / "bad.png", paths, titles=["just one"])


@pytest.mark.parametrize("with_normals", [False, True])
def test_render_network(tmp_path, with_normals):
    t = np.linspace(0, 2 * np.pi, 41)[:-1]
    points = np.r_[np.c_[np.cos(t), np.sin(t), 0 * t], np.c_[np.cos(t), 0 * t, np.sin(t)]]
    curves = [np.r_[np.arange(40), 0], np.r_[np.arange(40, 80), 40]]  # two closed loops
    normals = points if with_normals else None
    dpi = 2 * DPI  # arrows are thin lines: twice the resolution to get solid black pixels
    image = rgb(viz.render_network(tmp_path / "net.png", points, curves, normals,
                                   size=SIZE, dpi=dpi))
    assert image.shape == (SIZE[1] * dpi, SIZE[0] * dpi, 3)
    palette = colormaps["tab10"].colors
    assert near(image, palette[0]).sum() > 20 and near(image, palette[1]).sum() > 20
    assert (near(image, (0, 0, 0), tol=0.3).sum() > 20) == with_normals  # the black arrows
