"""Tests for hrnav_env.paper.figures: the paper's Figures 8-14 as PNG files."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")  # safety net: nothing here may need a display

import math
import pathlib
import struct
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from matplotlib.image import imread

from hrnav_env.paper import figures
from hrnav_env.paper.figures import DPI, FIGSIZE_IN, FigureInfo, make_figures
from hrnav_env.paper.scenario import MovingScenario

SMALL = {"samples": 200, "grid": 11}
EXPECTED = [
    ("8", "fig08_surface_exact"),
    ("9", "fig09_surface_fuzzy30"),
    ("10", "fig10_surface_fuzzy7_5"),
    ("11", "fig11_sigma_input"),
    ("12", "fig12_sigma_output"),
    ("13", "fig13_moving"),
    ("14", "fig14_moving_std"),
]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory):
    # a directory that does not exist yet: make_figures must create it (and its parent)
    return tmp_path_factory.mktemp("figs") / "nested" / "out"


@pytest.fixture(scope="module")
def figs(out_dir):
    return make_figures(out_dir, seed=0, **SMALL)


@pytest.fixture(scope="module")
def pixels(figs):
    return {f.number: imread(f.path) for f in figs}


def _by_number(infos):
    return {f.number: f for f in infos}


def _ihdr_size(path: pathlib.Path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path.name} is not a PNG"
    assert data[12:16] == b"IHDR", f"{path.name}: first chunk is not IHDR"
    return struct.unpack(">II", data[16:24])


def _n_colours(img: np.ndarray) -> int:
    """Distinct RGB(A) colours of an image, packed into one integer each."""
    q = np.round(np.asarray(img, dtype=np.float64) * 255).astype(np.int64)
    packed = q @ (256 ** np.arange(q.shape[-1], dtype=np.int64))
    return int(np.unique(packed).size)


def test_figure_list_covers_8_to_14_once_in_order(figs):
    assert all(isinstance(f, FigureInfo) for f in figs)
    assert [(f.number, f.name) for f in figs] == EXPECTED
    assert sorted(int(f.number) for f in figs) == list(range(8, 15))
    assert len({f.path for f in figs}) == len(figs)


def test_files_are_800x600_pngs_matching_their_info(figs, out_dir):
    assert (round(FIGSIZE_IN[0] * DPI), round(FIGSIZE_IN[1] * DPI)) == (800, 600)
    for f in figs:
        assert f.path.is_file()
        assert f.path.parent == out_dir
        assert f.path.name == f"{f.name}.png"
        width, height = _ihdr_size(f.path)
        assert (width, height) == (800, 600), f.name
        assert (f.width_px, f.height_px) == (width, height), f.name


def test_images_are_not_blank(figs, pixels):
    for f in figs:
        img = pixels[f.number]
        assert img.shape[:2] == (600, 800), f.name
        assert float(img[..., :3].std()) > 0.03, f"{f.name} looks blank"
        assert _n_colours(img) > 5, f"{f.name} has almost no colours"


def test_captions_describe_the_figures(figs):
    by = _by_number(figs)
    for f in figs:
        assert len(f.caption) > 40, f.name
    # the deviation from the paper must be stated where the sigma points are drawn
    assert "α=1" in by["11"].caption and "1e-3" in by["11"].caption
    assert "200" in by["8"].caption  # the number of dots drawn
    assert "30°" in by["9"].caption and "7.5°" in by["10"].caption


def test_fuzzy_30_deviates_more_from_exact_than_fuzzy_7_5(figs):
    # Section 6.1: the 30 deg surface deviates very much from the exact one, 7.5 deg much
    # less; Figures 9-10 draw that difference, and their captions give its size
    d = {}
    for sector in (30.0, 7.5):
        fn = figures.get_model(sector, figures.FUZZY_MEMBERSHIP).point
        diff = figures.surface_difference(fn, 0.3, SMALL["grid"])
        pr, ph = figures.heading_grid(0.3, SMALL["grid"])
        x = figures._with_headings(np.stack((pr, ph), axis=-1))
        # independently: the fuzzy model minus the exact crossing on the same grid
        np.testing.assert_allclose(diff, fn(x) - figures.crossing_point(x).point)
        d[sector] = float(np.hypot(diff[..., 0], diff[..., 1]).max())
    assert d[7.5] < 0.5 * d[30.0]
    by = _by_number(figs)
    for number, sector in (("9", 30.0), ("10", 7.5)):
        assert "fuzzy minus exact" in by[number].caption
        assert f"{d[sector]:.3f} m over the window" in by[number].caption


def test_fuzzy_figures_have_difference_panels(pixels):
    # the difference maps use a diverging red-blue scale: strongly blue and strongly red
    # pixels are present in Figures 9-10 and absent from the exact surface of Figure 8
    def reds_and_blues(img):
        r, g, b = img[..., 0], img[..., 1], img[..., 2]
        return int(np.sum((r > 0.6) & (b < 0.35) & (g < 0.35))), int(
            np.sum((b > 0.5) & (r < 0.3) & (g < 0.45)))

    for number in ("9", "10"):
        red, blue = reds_and_blues(pixels[number])
        assert red > 200 and blue > 200, number
    red8, _ = reds_and_blues(pixels["8"])
    assert red8 < reds_and_blues(pixels["9"])[0]


@pytest.mark.parametrize("mode", ["motion", "velocity", "fixed"])
def test_figure13_position_labels_are_clear_of_the_heading_lines(mode):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    Figure = figures._import_figure()
    fig = figures.moving_figure(Figure, MovingScenario(heading_mode=mode), 0.02)
    FigureCanvasAgg(fig)
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    labels = [t for t in ax.texts if t.get_gid() == "position label"]
    lines = [ln for ln in ax.lines if ln.get_gid() == "heading line"]
    assert len(labels) == 10 and len(lines) == 10
    t = np.linspace(0.0, 1.0, 400)[:, None]
    for label in labels:
        box = label.get_window_extent(renderer)
        for line in lines:
            a, b = ax.transData.transform(np.asarray(line.get_xydata()))
            p = a + t * (b - a)
            inside = ((p[:, 0] > box.x0) & (p[:, 0] < box.x1)
                      & (p[:, 1] > box.y0) & (p[:, 1] < box.y1))
            assert not inside.any(), (mode, label.get_text())


def test_same_seed_same_pixels_other_seed_changes_only_sampled_figures(figs, pixels, tmp_path):
    again = _by_number(make_figures(tmp_path / "same", seed=0, **SMALL))
    for number in ("11", "14"):
        np.testing.assert_array_equal(imread(again[number].path), pixels[number])
    other = _by_number(make_figures(tmp_path / "other", seed=1, **SMALL))
    assert not np.array_equal(imread(other["11"].path), pixels["11"])
    # Figure 13 draws no samples: the seed must not change it
    np.testing.assert_array_equal(imread(other["13"].path), pixels["13"])


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"samples": 9}, "samples"),
        ({"samples": 100.0}, "samples"),
        ({"samples": True}, "samples"),
        ({"grid": 4}, "grid"),
        ({"grid": 20.5}, "grid"),
        ({"window": 0.0}, "window"),
        ({"window": -0.1}, "window"),
        ({"window": math.nan}, "window"),
        ({"heading_std": 0.0}, "heading_std"),
        ({"heading_std": -0.02}, "heading_std"),
        ({"heading_std": math.inf}, "heading_std"),
        ({"seed": -1}, "seed"),
        ({"width_fraction": 0.0}, "width_fraction"),
        ({"width_fraction": math.inf}, "width_fraction"),
    ],
)
def test_bad_arguments_raise_value_error_naming_the_parameter(tmp_path, kwargs, name):
    target = tmp_path / "never"
    with pytest.raises(ValueError, match=name):
        make_figures(target, **kwargs)
    assert not target.exists()  # validation happens before anything is written


def test_moving_must_be_a_scenario(tmp_path):
    with pytest.raises(TypeError, match="moving"):
        make_figures(tmp_path, moving={"dt": 0.04})


def test_custom_scenario_is_used(tmp_path):
    # fixed headings: the caption names the mode and no heading-update jumps are claimed
    infos = _by_number(make_figures(tmp_path, moving=MovingScenario(heading_mode="fixed"),
                                    **SMALL))
    assert "'fixed'" in infos["13"].caption
    assert "jumps" not in infos["14"].caption


def test_missing_matplotlib_gives_install_hint(tmp_path, monkeypatch):
    # a None entry makes the import fail as if matplotlib were not installed
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(ImportError, match=r"hrnav\[paper\]"):
        make_figures(tmp_path / "x", **SMALL)
    assert not (tmp_path / "x").exists()


def test_module_import_does_not_import_matplotlib():
    code = ("import sys, hrnav_env.paper.figures; "
            "sys.exit(1 if 'matplotlib' in sys.modules else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=False)
    assert res.returncode == 0, res.stderr or "matplotlib imported at module level"


def test_ellipse_points_lie_on_the_k_sigma_contour():
    cov = np.array([[0.0213, 0.0114], [0.0114, 0.0159]])  # Table 2, computed, 2 inputs
    mean = np.array([0.35, 7.77])
    pts = figures._ellipse(mean, cov, 2.0, n=64)
    d = pts - mean
    q = np.einsum("ni,ij,nj->n", d, np.linalg.inv(cov), d)
    np.testing.assert_allclose(q, 4.0, rtol=1e-10)
