"""Render operations: determinism, statistics each texture must have, compositing, light, blur."""

import cv2
import numpy as np
import pytest

from jacquard_cl_gen.recipe import parse_recipe
from jacquard_cl_gen.render import (
    composite,
    prepare_scene,
    render_background,
    render_task,
    task_rng,
)
from jacquard_cl_gen.render.light import temperature_gain

SIZE = 128
FAMILIES = ("wood", "tiles", "marble", "noise", "fabric", "plain")


def task(ops: str = "", seed: int = 0, base_dir=None):
    """A TaskSpec from a YAML fragment of operations, through the real recipe parser."""
    text = (
        "name: t\nversion: '1'\ncategories: {top: 1}\nselect: {per_category: 2}\n"
        "splits: {train: 1, val: 0, test: 1}\n"
        f"tasks:\n  - {{id: A, seed: {seed}{', ' + ops if ops else ''}}}\n"
    )
    path = None if base_dir is None else base_dir / "r.yaml"
    return parse_recipe(text, path).tasks[0]


@pytest.fixture(scope="module")
def scene():
    """A 512² source: a textured disk object (mask 0/255) on a grey table, depth a tilted plane."""
    rng = np.random.default_rng(0)
    size = 512
    yy, xx = np.mgrid[0:size, 0:size]
    mask = (((xx - 260) ** 2 + (yy - 250) ** 2) < 110**2).astype(np.uint8) * 255
    rgb = np.full((size, size, 3), 170, np.uint8)
    texture = rng.integers(0, 120, (size, size, 3)).astype(np.uint8)
    rgb[mask > 0] = (texture[mask > 0] + np.array([30, 60, 120])).clip(0, 255).astype(np.uint8)
    depth = (0.6 + 0.0002 * xx).astype(np.float32)
    depth[mask > 0] -= 0.05
    return prepare_scene(rgb, depth, mask, SIZE)


def test_prepare_scene_resizes_once_by_area(scene):
    assert scene.rgb.shape == (SIZE, SIZE, 3) and scene.rgb.dtype == np.uint8
    assert scene.fg_premul.dtype == scene.alpha.dtype == scene.depth.dtype == np.float32
    assert scene.mask.dtype == np.uint8 and scene.size == SIZE
    np.testing.assert_array_equal(scene.mask, np.rint(scene.alpha * 255).astype(np.uint8))
    assert scene.alpha[64, 65] == 1.0 and scene.alpha[2, 2] == 0.0
    edge = scene.alpha[(scene.alpha > 0) & (scene.alpha < 1)]
    assert edge.size > 0  # a soft edge
    inside = scene.alpha == 1
    np.testing.assert_array_equal(np.rint(scene.fg_premul[inside] * 255), scene.rgb[inside])
    assert np.all(scene.fg_premul[scene.alpha == 0] == 0)
    assert abs(float(scene.depth[0, 0]) - 0.6) < 0.01


@pytest.mark.parametrize("family", FAMILIES)
def test_backgrounds_are_deterministic_per_sample_and_vary_across_samples(family):
    spec = task(f"background: {{family: {family}}}").operation("background")
    a = render_background(spec, SIZE, task_rng(0, "obj/0"))
    again = render_background(spec, SIZE, task_rng(0, "obj/0"))
    other = render_background(spec, SIZE, task_rng(0, "obj/1"))
    assert a.shape == (SIZE, SIZE, 3) and a.dtype == np.float32
    assert 0 <= a.min() and a.max() <= 1
    np.testing.assert_array_equal(a, again)
    least = 0.001 if family == "plain" else 0.01  # plain differs only by its faint noise
    assert np.abs(a - other).mean() > least
    assert np.abs(a - render_background(spec, SIZE, task_rng(1, "obj/0"))).mean() > least


def spectrum_peak(profile: np.ndarray) -> int:
    power = np.abs(np.fft.rfft(profile - profile.mean()))
    return int(np.argmax(power[1:]) + 1)


def test_tiles_repeat_with_the_tile_period():
    spec = task("background: {family: tiles, count: 4, tint: 0.1}").operation("background")
    image = render_background(spec, SIZE, task_rng(0, "x/0"))
    assert spectrum_peak(image.mean(axis=(0, 2))) % 4 == 0  # grout every 32 px
    assert spectrum_peak(image.mean(axis=(1, 2))) % 4 == 0
    grout = np.array([222, 218, 208]) / 255
    assert (np.abs(image - grout).max(axis=2) < 0.02).mean() > 0.05  # grout lines are present


def test_plain_is_flat_and_vignetted():
    spec = task("background: {family: plain, color: [80, 90, 100], vignette: 0.5}").operation(
        "background"
    )
    image = render_background(spec, SIZE, task_rng(0, "x/0"))
    centre = image[48:80, 48:80].mean()
    corners = np.mean(
        [image[:8, :8].mean(), image[:8, -8:].mean(), image[-8:, :8].mean(), image[-8:, -8:].mean()]
    )
    assert corners < 0.75 * centre
    assert image[48:80, 48:80].std(axis=(0, 1)).max() < 0.03
    flat = render_background(
        task("background: {family: plain, vignette: 0}").operation("background"),
        SIZE,
        task_rng(0, "x/0"),
    )
    assert flat.std(axis=(0, 1)).max() < 0.005


def test_wood_grain_runs_along_x():
    image = render_background(
        task("background: {family: wood}").operation("background"), SIZE, task_rng(0, "x/0")
    )
    luma = image.mean(axis=2)
    assert np.abs(np.diff(luma, axis=0)).mean() > 2 * np.abs(np.diff(luma, axis=1)).mean()


def test_fabric_weave_repeats_every_four_threads():
    spec = task("background: {family: fabric, threads: 32, weave: twill}").operation("background")
    image = render_background(spec, SIZE, task_rng(0, "x/0"))  # 4 px per thread
    repeat = np.abs(image[:, 16:] - image[:, :-16]).mean()  # same weave phase
    opposite = np.abs(image[:, 8:] - image[:, :-8]).mean()  # warp <-> weft
    assert repeat < 0.5 * opposite


def test_marble_is_light_with_few_dark_veins():
    image = render_background(
        task("background: {family: marble}").operation("background"), SIZE, task_rng(0, "x/0")
    )
    luma = image.mean(axis=2)
    assert np.median(luma) > 0.8
    dark = (luma < 0.6).mean()
    assert 0.002 < dark < 0.2


def test_noise_spans_its_palette():
    spec = task("background: {family: noise, colors: [[0, 0, 255], [255, 0, 0]]}").operation(
        "background"
    )
    image = render_background(spec, SIZE, task_rng(0, "x/0"))
    assert image[..., 1].max() == 0
    assert image[..., 0].max() > 0.99 and image[..., 2].max() > 0.99
    assert 0.1 < image[..., 0].mean() < 0.9


def test_image_background_cover_and_tile(tmp_path):
    picture = np.zeros((50, 80, 3), np.uint8)
    picture[:25] = (0, 0, 255)  # BGR red top half
    picture[25:, :40] = (0, 255, 0)
    cv2.imwrite(str(tmp_path / "bg.png"), picture)
    cover = task("background: {image: bg.png, fit: cover}", base_dir=tmp_path).operation(
        "background"
    )
    a = render_background(cover, SIZE, task_rng(0, "x/0"))
    np.testing.assert_array_equal(a, render_background(cover, SIZE, task_rng(0, "x/1")))
    assert a[5, SIZE // 2, 0] > 0.95 and a[-5, 5, 1] > 0.95  # red top, green bottom-left
    tile = task("background: {image: bg.png, fit: tile, repeats: 4}", base_dir=tmp_path).operation(
        "background"
    )
    b = render_background(tile, SIZE, task_rng(0, "x/0"))
    c = render_background(tile, SIZE, task_rng(0, "x/1"))
    assert b.shape == (SIZE, SIZE, 3) and not np.array_equal(b, c)
    np.testing.assert_array_equal(b[:, :-51], b[:, 51:])  # tile 32 x 51 px
    np.testing.assert_array_equal(b[:-32], b[32:])


def test_composite_keeps_the_object_and_replaces_the_background(scene):
    background = np.zeros((SIZE, SIZE, 3), np.float32)
    background[..., 1] = 0.8
    out = composite(scene.fg_premul, scene.alpha, background)
    inside, outside = scene.alpha == 1, scene.alpha == 0
    np.testing.assert_array_equal(out[inside], scene.fg_premul[inside])
    np.testing.assert_allclose(out[outside], background[outside])
    edge = (scene.alpha > 0.3) & (scene.alpha < 0.7)
    expected = scene.fg_premul[edge] + (1 - scene.alpha[edge])[:, None] * background[edge]
    np.testing.assert_allclose(out[edge], expected, atol=1e-6)


def test_render_task_with_background(scene):
    rgb, depth = render_task(task("background: {family: tiles}"), scene, "obj/0")
    inside, outside = scene.alpha == 1, scene.alpha == 0
    assert rgb.dtype == np.uint8 and rgb.shape == (SIZE, SIZE, 3)
    np.testing.assert_array_equal(rgb[inside], scene.rgb[inside])
    assert np.abs(rgb[outside].astype(int) - scene.rgb[outside]).mean() > 20
    assert depth is scene.depth
    again, _ = render_task(task("background: {family: tiles}"), scene, "obj/0")
    np.testing.assert_array_equal(rgb, again)
    other, _ = render_task(task("background: {family: tiles}"), scene, "obj/1")
    assert not np.array_equal(rgb, other)


def test_original_task_is_the_resized_source_untouched(scene):
    rgb, depth = render_task(task(""), scene, "obj/0")
    assert rgb is scene.rgb and depth is scene.depth


def test_task_rng_is_fixed():
    # computed once from sha256("7:abc/1"); a change in seeding must show up here
    assert task_rng(7, "abc/1").integers(1 << 30) == 569943581
    assert task_rng(7, "abc/1").random() == task_rng(7, "abc/1").random()


def brightness(scene, ops):
    return render_task(task(ops), scene, "obj/0")[0].astype(np.float64)


def test_light_gain_and_gamma_are_monotone(scene):
    dim, same, bright = (brightness(scene, f"light: {{gain: {g}}}") for g in (0.5, 1.0, 1.5))
    assert dim.mean() < same.mean() < bright.mean()
    assert np.abs(same - scene.rgb).max() <= 1
    assert np.all(dim <= same) and np.all(same <= bright)
    low, high = (brightness(scene, f"light: {{gamma: {g}}}") for g in (0.8, 1.6))
    assert np.all(high <= low) and high.mean() < low.mean() - 10
    lifted = brightness(scene, "light: {brightness: 0.1}")
    assert lifted.mean() > same.mean() + 20


def test_light_temperature_warms_and_cools(scene):
    warm = temperature_gain(3000)
    cool = temperature_gain(10000)
    assert warm[0] > warm[2] and cool[2] > cool[0]
    np.testing.assert_allclose(temperature_gain(6500), 1, atol=1e-6)
    w = brightness(scene, "light: {temperature: 3000}").mean(axis=(0, 1))
    c = brightness(scene, "light: {temperature: 10000}").mean(axis=(0, 1))
    assert w[0] / w[2] > c[0] / c[2]


def test_gradient_brightens_the_lit_side(scene):
    lit = brightness(scene, "light: {gradient: {direction_deg: 0, strength: 0.5}}")
    assert lit[:, -20:].mean() > 1.3 * lit[:, :20].mean()
    top = brightness(scene, "light: {gradient: {direction_deg: 90, strength: 0.5}}")
    assert top[:20].mean() > 1.3 * top[-20:].mean()


def test_shadow_only_darkens_the_background(scene):
    plain = brightness(scene, "light: {gain: 1.0}")
    shaded = brightness(scene, "light: {shadow: {offset: [10, 10], blur: 2, opacity: 0.6}}")
    assert np.all(shaded <= plain + 1e-9)
    inside = scene.alpha == 1
    np.testing.assert_array_equal(shaded[inside], plain[inside])
    darker = (plain - shaded).max(axis=2) > 20
    assert darker.sum() > 50
    ys, xs = np.nonzero(darker)
    oy, ox = np.nonzero(inside)
    assert xs.mean() > ox.mean() + 5 and ys.mean() > oy.mean() + 5  # cast down-right
    assert not darker[:, :36].any() and not darker[:36].any()


def test_blur_reduces_high_frequencies_and_leaves_depth_alone(scene):
    def detail(image):
        return cv2.Laplacian(image.astype(np.float32).mean(axis=2), cv2.CV_32F).var()

    rgb, depth = render_task(task("blur: {sigma: 1.5}"), scene, "obj/0")
    assert detail(rgb) < 0.2 * detail(scene.rgb)
    assert depth is scene.depth
    rgb2, depth2 = render_task(task("blur: {sigma: 1.5, depth: true}"), scene, "obj/0")
    np.testing.assert_array_equal(rgb2, rgb)
    assert depth2.dtype == np.float32 and not np.array_equal(depth2, scene.depth)
    assert np.abs(np.diff(depth2, axis=0)).max() < np.abs(np.diff(scene.depth, axis=0)).max()


def test_operations_compose_in_order(scene):
    rgb, _ = render_task(
        task("background: {family: plain}, light: {gain: 0.5}, blur: {sigma: 1}"), scene, "obj/0"
    )
    only_background, _ = render_task(task("background: {family: plain}"), scene, "obj/0")
    assert rgb.mean() < 0.6 * only_background.mean()
    assert detail_low(rgb) < detail_low(only_background)


def detail_low(image):
    return np.abs(np.diff(image.astype(np.float32), axis=1)).mean()


def test_prepare_scene_takes_a_soft_mask_as_partial_coverage():
    rgb = np.full((256, 256, 3), 200, np.uint8)
    mask = np.zeros((256, 256), np.uint8)
    mask[:, :128] = 255
    mask[:, 128:] = 128
    prepared = prepare_scene(rgb, np.ones((256, 256), np.float32), mask, 32)
    np.testing.assert_allclose(prepared.alpha[:, 20:], 128 / 255, atol=1 / 255)
    np.testing.assert_allclose(prepared.fg_premul[:, 20:], 200 * 128 / 255 / 255, atol=1 / 255)
    np.testing.assert_allclose(prepared.fg_premul[:, :12], 200 / 255, atol=1e-6)
    assert prepared.depth.shape == (32, 32) and prepared.depth.dtype == np.float32


# ---------------------------------------------------------------- exact arithmetic (render/exact.py)
def test_own_sine_matches_the_library_to_a_few_ulps():
    from jacquard_cl_gen.render import exact

    turns = np.random.default_rng(3).uniform(-5, 5, 20000)
    assert np.abs(exact.sin_turns(turns) - np.sin(2 * np.pi * turns)).max() < 1e-14
    sin, cos = exact.sincos_degrees(turns * 360)
    assert np.abs(sin - np.sin(2 * np.pi * turns)).max() < 1e-13
    assert np.abs(cos - np.cos(2 * np.pi * turns)).max() < 1e-13
    # exact where the reduction is exact
    assert exact.sincos_degrees(90.0)[0] == 1.0 and exact.sincos_degrees(180.0)[0] == 0.0
    single_turns = turns.astype(np.float32)
    single = exact.sin_turns(single_turns)
    reference = np.sin(2 * np.pi * single_turns.astype(np.float64))
    assert single.dtype == np.float32 and np.abs(single - reference).max() < 1e-6


def test_own_log_exp_power_match_the_library():
    from jacquard_cl_gen.render import exact

    x = np.random.default_rng(4).uniform(1e-6, 1e3, 20000)
    np.testing.assert_allclose(exact.log2(x), np.log2(x), rtol=0, atol=4e-15 * 10)
    np.testing.assert_allclose(exact.exp(np.log(x)), x, rtol=3e-15)
    np.testing.assert_allclose(exact.power(x, 1.37), x**1.37, rtol=3e-14)
    assert exact.power(0.0, 2.5) == 0.0 and exact.power(1.0, 7.3) == 1.0
    u = np.linspace(0, 1, 1001)
    assert np.abs(exact.power_unit(u, 12) - u**12).max() < 1e-5


def test_one_rounding_rule_ties_to_even():
    from jacquard_cl_gen.render import exact

    levels = (np.arange(256, dtype=np.float32) + np.float32(0.5)) / np.float32(255)
    got = exact.unit_to_uint8(
        np.array([-1.0, 0.0, 0.5 / 255, 1.5 / 255, 1.0, 2.0, np.nan], np.float64)
    )
    assert got.tolist() == [0, 0, 0, 2, 255, 255, 0]
    assert exact.unit_to_uint8(levels).dtype == np.uint8
    assert exact.round_half_even_div(np.array([1, 3, 5, 7, 8]), 2).tolist() == [0, 2, 2, 4, 4]


@pytest.mark.parametrize(
    "shape,out",
    [((64, 64), (14, 14)), ((50, 37), (7, 20)), ((30, 30), (45, 60)), ((1024, 1024), (224, 224))],
)
def test_area_resize_is_the_exact_integer_area_mean(shape, out):
    from jacquard_cl_gen.render.resample import area_sum

    rng = np.random.default_rng(5)
    image = rng.integers(0, 256, shape + (3,), dtype=np.uint8)

    def weights(n_in, n_out):  # overlap of [i n_out, (i+1) n_out) and [j n_in, (j+1) n_in)
        i, j = np.arange(n_in)[None, :], np.arange(n_out)[:, None]
        overlap = np.minimum((i + 1) * n_out, (j + 1) * n_in) - np.maximum(i * n_out, j * n_in)
        return np.maximum(overlap, 0) // np.gcd(n_in, n_out)

    rows, cols = weights(shape[0], out[0]), weights(shape[1], out[1])
    sums, divisor = area_sum(image, *out)
    if shape[0] <= 64:
        expected = np.einsum("ji,ikc,lk->jlc", rows, image.astype(np.int64), cols)
        np.testing.assert_array_equal(sums, expected)
    assert divisor == rows.sum(1)[0] * cols.sum(1)[0]
    assert sums.flags.c_contiguous and sums.shape == out + (3,)
    # 1024 -> 224: weights are multiples of 1/7 of a source pixel, 32 of them per output pixel
    if shape[0] == 1024:
        assert divisor == 32 * 32 and set(np.unique(rows)) <= set(range(8))
        block = image[:32, :32].astype(np.int64)  # output (0..6, 0..6) covers exactly this block
        assert sums[:7, :7].sum() == block.sum() * 7 * 7


def test_gaussian_blur_is_the_separable_sum_with_mirrored_edges():
    from jacquard_cl_gen.render import resample

    image = np.random.default_rng(6).random((21, 17), dtype=np.float32)
    taps = resample.gaussian_taps(1.5)
    assert abs(taps.sum() - 1) < 1e-15 and len(taps) == 2 * 5 + 1
    radius = len(taps) // 2

    def mirror(i, n):
        period = 2 * (n - 1)
        i = abs(i) % period
        return period - i if i >= n else i

    expected = np.zeros(image.shape)
    for y in range(21):
        for x in range(17):
            expected[y, x] = sum(
                taps[a + radius] * taps[b + radius] * image[mirror(y + a, 21), mirror(x + b, 17)]
                for a in range(-radius, radius + 1)
                for b in range(-radius, radius + 1)
            )
    np.testing.assert_allclose(resample.gaussian_blur(image, 1.5), expected, atol=1e-6)
    zero = resample.gaussian_blur(np.ones((9, 9), np.float32), 1.0, border="zero")
    assert zero[4, 4] > 0.99 and zero[0, 0] < 0.6  # zeros come in at the border


def test_shift_moves_by_whole_and_fractional_pixels():
    from jacquard_cl_gen.render import resample

    image = np.zeros((8, 8), np.float32)
    image[2, 3] = 1.0
    moved = resample.shift(image, 2, 1)
    assert moved[3, 5] == 1.0 and moved.sum() == 1.0
    half = resample.shift(image, 0.5, 0)
    assert half[2, 3] == 0.5 and half[2, 4] == 0.5
    assert resample.shift(image, 9, 0).sum() == 0  # pushed out of the frame


def test_render_uses_no_opencv_float_kernels(scene, monkeypatch):
    """Every task renders with OpenCV's float kernels removed: nothing on the pixel path calls them.
    (``cv2.LUT`` stays: a lookup copies table entries, see test_lookup_copies_table_entries.)"""
    for name in (
        "resize",
        "GaussianBlur",
        "warpAffine",
        "pow",
        "convertScaleAbs",
        "multiply",
        "add",
        "exp",
        "log",
    ):
        monkeypatch.delattr(cv2, name)
    for ops in (
        "background: {family: marble, scale: 1.2, turbulence: 1.0, sharpness: 12}",
        "background: {family: noise, cells: 3, octaves: 5, persistence: 0.55}",
        "light: {gain: 1.25, temperature: 9500, gradient: {direction_deg: 135, strength: 0.45}, "
        "shadow: {offset: [7, 7], blur: 5, opacity: 0.55}}",
        "light: {gain: 0.6, gamma: 1.25, temperature: 3200}",
        "blur: {sigma: 2.0, depth: true}",
    ):
        rgb, depth = render_task(task(ops), scene, "obj/0")
        assert rgb.dtype == np.uint8 and depth.dtype == np.float32


def test_lookup_copies_table_entries():
    """pixels.lookup and pixels.unit against numpy's gather: the very table entries, bit for bit."""
    from jacquard_cl_gen.render.pixels import level_image, lookup, unit

    rng = np.random.default_rng(3)
    levels = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
    levels[0, :, :] = np.arange(53)[:, None]
    for table in (
        rng.random((1, 256, 3), dtype=np.float32) - np.float32(0.5),
        rng.integers(0, 256, (1, 256, 3), dtype=np.uint8),
    ):
        table.reshape(-1)[:3] = (-0.0, np.nan, np.inf) if table.dtype == np.float32 else (0, 1, 2)
        expected = np.stack([table[0, levels[..., c], c] for c in range(3)], axis=-1)
        got = lookup(levels, table)
        assert got.dtype == table.dtype and got.tobytes() == expected.tobytes()
    assert unit(levels).tobytes() == (levels.astype(np.float32) * np.float32(1 / 255)).tobytes()
    assert np.array_equal(level_image()[0, :, 1], np.arange(256))


def test_pointwise_light_is_one_lookup_of_the_level_table(scene):
    """A light without shadow or gradient is read from its 256-level table: the same bytes as
    relighting the float image and rounding it, for gains, brightness and gammas either way."""
    from jacquard_cl_gen.render import light
    from jacquard_cl_gen.render.pixels import to_uint8, unit

    for ops in (
        "light: {gain: 0.6, gamma: 1.25, temperature: 3200}",
        "light: {gain: 2.5, brightness: -0.3, gamma: 0.4, temperature: 1500}",
        "light: {gain: 0.3, brightness: 0.2}",
        "light: {gain: 1.7, temperature: 30000, gamma: 3.0}",
    ):
        spec = task(ops).operation("light")
        assert light.pointwise(spec)
        rgb, _ = render_task(task(ops), scene, "obj/0")
        assert (
            rgb.tobytes()
            == to_uint8(light.apply_light(unit(scene.rgb), scene.alpha, spec)).tobytes()
        )
    spec = task("light: {gain: 1.2, shadow: {offset: [3, 3], blur: 2, opacity: 0.5}}").operation(
        "light"
    )
    assert not light.pointwise(spec)
    with pytest.raises(ValueError, match="position"):
        light.level_table(spec)


def test_zero_border_blur_of_a_small_support_is_the_whole_image_blur():
    """The zero-border blur computes only the support's window widened by the radius; every
    pixel, -0.0 and NaN included, is the one the blur of the whole image gives."""
    from jacquard_cl_gen.render import resample

    rng = np.random.default_rng(4)
    for trial in range(40):
        image = np.zeros((60, 70) if trial % 2 else (60, 70, 3), np.float32)
        r, c = rng.integers(0, 50, 2)
        image[r : r + 8, c : c + 9] = rng.random(
            image[r : r + 8, c : c + 9].shape, dtype=np.float32
        )
        image[rng.random(image.shape) < 0.02] = -0.0
        if trial % 5 == 0:
            image[r, c] = np.nan
        sigma = float(rng.choice([0.6, 2.0, 5.0]))
        windowed = resample.gaussian_blur(image, sigma, border="zero")
        taps = resample.gaussian_taps(sigma).astype(np.float32)
        whole = resample._blur(image, taps, len(taps) // 2, "constant")
        assert windowed.view(np.uint32).tobytes() == whole.view(np.uint32).tobytes()
    assert not resample.gaussian_blur(np.zeros((5, 5), np.float32), 1.0, border="zero").any()


def test_standard_normal_is_box_muller_with_our_own_log_and_sine():
    import math

    from jacquard_cl_gen.render.exact import standard_normal

    draws = standard_normal(np.random.default_rng(7), (3, 1001))
    assert draws.shape == (3, 1001)
    uniforms = np.random.default_rng(7).random(2 * 1502)
    u1, u2 = 1.0 - uniforms[:1502], uniforms[1502:]
    # independent oracle: the C library's log / cos / sin, equal to within rounding
    oracle = [math.sqrt(-2 * math.log(a)) * math.cos(2 * math.pi * b) for a, b in zip(u1, u2)]
    oracle += [math.sqrt(-2 * math.log(a)) * math.sin(2 * math.pi * b) for a, b in zip(u1, u2)]
    np.testing.assert_allclose(draws.ravel(), np.array(oracle)[:3003], rtol=1e-12, atol=1e-12)
    many = standard_normal(np.random.default_rng(1), 200_000)
    assert abs(many.mean()) < 0.01 and abs(many.std() - 1) < 0.01
