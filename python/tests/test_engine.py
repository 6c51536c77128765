"""Engine.integrate against the CLI's `cells` and an f64 numpy reference; labels; Density."""

from __future__ import annotations

import numpy as np
import pytest

import swarmcover as sc
from conftest import cell_centres, gauss_pdf, reference, run_cli

SPEC = "gauss:cx=3,cy=3,sigma2=1,w=1 + gauss:cx=7,cy=6.5,sigma2=0.4,w=0.5 + uniform:value=0.01"


def psi_numpy(world, grid):
    x, y = cell_centres(world, grid)
    return gauss_pdf(x, y, 3, 3, 1, 1) + gauss_pdf(x, y, 7, 6.5, 0.4, 0.5) + 0.01


def adversarial_positions(rng):
    """Random points, a tight cluster, duplicates, points on a curve and on cell centres
    and corners of a 64 x 40 grid over (-1, 2, 9, 8)."""
    random = rng.uniform((-1, 2), (9, 8), size=(12, 2))
    cluster = np.array([5.0, 5.0]) + rng.normal(scale=1e-3, size=(5, 2))
    duplicates = np.array([[2.0, 3.0], [2.0, 3.0], [2.0, 3.0]])
    s = np.linspace(0, np.pi, 7)
    curve = np.stack([4 + 3 * np.cos(s), 5 + 2.5 * np.sin(s)], axis=1)
    dx, dy = 10 / 64, 6 / 40
    aligned = np.array([[-1 + 10 * dx, 2 + 4 * dy], [-1 + 20.5 * dx, 2 + 30.5 * dy], [-1 + 40 * dx, 2 + 4 * dy]])
    outside = np.array([[12.0, 5.0]])
    return np.concatenate([random, cluster, duplicates, curve, aligned, outside])


WORLD = (-1.0, 2.0, 9.0, 8.0)
GRID = (64, 40)


def parse_cells(text: str):
    lines = text.strip().splitlines()
    assert lines[0] == "agent,mass,cx,cy,cost,cells"
    rows, pairs, in_pairs = [], [], False
    for line in lines[1:]:
        if line == "k,l":
            in_pairs = True
            continue
        vals = line.split(",")
        if in_pairs:
            pairs.append([int(v) for v in vals])
        else:
            rows.append([float(v) for v in vals])
    return np.array(rows), np.array(pairs, dtype=np.int64).reshape(-1, 2)


def test_integrate_equals_cli_cells_exactly(rng):
    pos = adversarial_positions(rng)
    stdin = "".join(f"{float(x)!r},{float(y)!r}\n" for x, y in pos)
    out = run_cli(
        ["cells", "--world=" + ",".join(map(str, WORLD)), "--grid", "64x40", "--density", SPEC,
         "--backend", "cpu", "--neighbours"],
        stdin,
    )
    assert out.returncode == 0, out.stderr
    rows, pairs = parse_cells(out.stdout)
    eng = sc.Engine(world=WORLD, grid=GRID, backend="cpu")
    res = eng.integrate(SPEC, pos)
    # The CLI prints shortest round-trip floats, so equality is exact.
    np.testing.assert_array_equal(res.mass, rows[:, 1])
    np.testing.assert_array_equal(res.centroid, rows[:, 2:4])
    np.testing.assert_array_equal(res.cost, rows[:, 4])
    np.testing.assert_array_equal(res.cells, rows[:, 5].astype(np.int64))
    np.testing.assert_array_equal(res.neighbours, pairs)


def test_integrate_and_labels_equal_numpy_reference(rng):
    pos = adversarial_positions(rng)
    eng = sc.Engine(world=WORLD, grid=GRID, backend="cpu")
    res = eng.integrate(sc.Density(SPEC, world=WORLD), pos)
    labels, mass, centroid, cost, cells = reference(WORLD, GRID, psi_numpy(WORLD, GRID), pos)
    got = eng.labels()
    assert got.shape == (GRID[1], GRID[0]) and got.dtype == np.int32
    np.testing.assert_array_equal(got, labels)
    np.testing.assert_array_equal(res.cells, cells)
    np.testing.assert_allclose(res.mass, mass, rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(res.centroid, centroid, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(res.cost, cost, rtol=1e-10, atol=1e-15)
    assert res.empty.tolist() == ((cells == 0) | (mass <= 0)).tolist()
    assert res.total_mass == pytest.approx(mass.sum(), rel=1e-12)
    # Neighbours: pairs whose labels touch along a side, from the numpy labels.
    touch = set()
    for a, b in [(labels[:, :-1], labels[:, 1:]), (labels[:-1, :], labels[1:, :])]:
        m = a != b
        for k, l in zip(a[m], b[m]):
            touch.add((min(k, l), max(k, l)))
    assert sorted(touch) == [tuple(p) for p in res.neighbours.tolist()]


def test_density_values_equal_numpy_formula(rng):
    d = sc.Density(SPEC, world=WORLD)
    pts = rng.uniform((-3, 0), (11, 10), size=(500, 2))
    want = gauss_pdf(pts[:, 0], pts[:, 1], 3, 3, 1, 1) + gauss_pdf(pts[:, 0], pts[:, 1], 7, 6.5, 0.4, 0.5) + 0.01
    np.testing.assert_allclose(d.values(pts), want, rtol=1e-13)
    # Windows: a term active only from t = 5.
    w = sc.Density("uniform:value=1 + uniform:value=2,from=5", world=WORLD)
    assert w.values([[0, 0]], t=4.9).tolist() == [1.0]
    assert w.values([[0, 0]], t=5.0).tolist() == [3.0]


def test_labels_row_zero_is_y0():
    eng = sc.Engine(world=(0, 0, 10, 10), grid=(32, 32), backend="cpu")
    eng.integrate("uniform", [[9.0, 9.0], [1.0, 1.0]])
    lab = eng.labels()
    assert lab[0, 0] == 1 and lab[-1, -1] == 0


def test_results_are_readonly_numpy_arrays():
    eng = sc.Engine(grid=32, backend="cpu")
    res = eng.integrate("uniform", [[1.0, 1.0], [8.0, 8.0]])
    for arr in (res.mass, res.centroid, res.cost, res.cells, eng.labels()):
        assert isinstance(arr, np.ndarray) and not arr.flags.writeable
    with pytest.raises(ValueError):
        res.mass[0] = 1.0
    assert res.centroid.shape == (2, 2) and res.neighbours.shape == (1, 2)


def test_positions_accept_lists_ints_and_strided_arrays():
    eng = sc.Engine(grid=48, backend="cpu")
    base = eng.integrate("uniform", np.array([[2.0, 3.0], [7.0, 5.0]]))
    strided = np.array([[2.0, 9.0, 3.0], [7.0, 9.0, 5.0]])[:, ::2]  # a non-contiguous view
    fortran = np.asfortranarray([[2.0, 3.0], [7.0, 5.0]])  # contiguous, but column-major
    for p in ([[2, 3], [7, 5]], strided, fortran, np.array([[2, 3], [7, 5]], dtype=np.int32)):
        np.testing.assert_array_equal(eng.integrate("uniform", p).mass, base.mass)


def test_density_from_image_orientation_and_constant():
    world = (0.0, 0.0, 10.0, 10.0)
    eng = sc.Engine(world=world, grid=64, backend="cpu")
    pos = [[5.0, 8.0], [5.0, 2.0]]
    const = eng.integrate(sc.Density.from_image(np.full((7, 5), 0.25), world=world, scale=2.0), pos)
    uni = eng.integrate("uniform:value=0.5", pos)
    np.testing.assert_allclose(const.mass, uni.mass, rtol=1e-12)
    np.testing.assert_allclose(const.centroid, uni.centroid, rtol=1e-12)
    top = np.zeros((10, 10), dtype=np.uint8)
    top[:5] = 255  # the image's top half: y > 5 in the world
    res = eng.integrate(sc.Density.from_image(top, world=world), pos)
    assert res.mass[0] > 20 * res.mass[1]
    rgb = np.zeros((10, 10, 3), dtype=np.uint8)
    rgb[:5] = (255, 255, 255)
    np.testing.assert_allclose(
        eng.integrate(sc.Density.from_image(rgb, world=world), pos).mass, res.mass, rtol=1e-6
    )


@pytest.mark.parametrize(
    "kwargs, density, positions, message",
    [
        ({}, "uniform", [[np.nan, 1.0]], "agent 0 has a non-finite position (NaN, 1)"),
        ({}, "gauss:cx=1", [[1.0, 1.0]], "invalid density"),
        ({}, "bogus", [[1.0, 1.0]], "unknown density term `bogus`"),
        ({}, "uniform", np.zeros((0, 2)), "no agents"),
        ({}, "uniform", np.zeros((3, 3)), "positions must have shape (N, 2), got (3, 3)"),
        ({}, "uniform", np.zeros(4), "positions must have shape (N, 2), got (4,)"),
        ({}, "uniform", [["a", "b"]], "positions must be an array of numbers"),
        ({}, 3.0, [[1.0, 1.0]], "density must be a SPEC string or a swarmcover.Density"),
        ({"world": (10, 0, 0, 10)}, "uniform", [[1.0, 1.0]], "invalid world rectangle"),
        ({"grid": (0, 4)}, "uniform", [[1.0, 1.0]], "invalid grid"),
        ({"backend": "tpu"}, "uniform", [[1.0, 1.0]], 'backend must be "auto", "cpu" or "gpu"'),
    ],
)
def test_bad_input_is_value_error(kwargs, density, positions, message):
    with pytest.raises(ValueError) as e:
        eng = sc.Engine(**{"grid": 16, "backend": "cpu", **kwargs})
        eng.integrate(density, positions)
    assert message in str(e.value)
    assert "\n" not in str(e.value)


def test_error_messages_equal_the_cli():
    for density, stdin in [("bogus", "1,1\n"), ("uniform", "nan,1\n"), ("ring:cx=1,cy=1", "1,1\n")]:
        out = run_cli(["cells", "--grid", "16x16", "--backend", "cpu", "--density", density], stdin)
        assert out.returncode != 0
        cli_line = out.stderr.strip().removeprefix("swarmcover: ")
        with pytest.raises(ValueError) as e:
            sc.Engine(grid=16, backend="cpu").integrate(density, [[float(v) for v in stdin.split(",")]])
        py = str(e.value)
        # The CLI names the input line for a bad CSV value; the library message is the same.
        assert py == cli_line or cli_line.endswith("not finite") or py in cli_line, (py, cli_line)


def test_inverted_world_message_equals_cli():
    out = run_cli(["cells", "--world", "10,0,0,10", "--grid", "16x16", "--density", "uniform"], "1,1\n")
    with pytest.raises(ValueError) as e:
        sc.Engine(world=(10, 0, 0, 10), grid=16)
    assert out.stderr.strip() == f"swarmcover: {e.value}"


def test_labels_before_integrate_and_when_not_kept():
    with pytest.raises(ValueError, match="call integrate first"):
        sc.Engine(grid=8, backend="cpu").labels()
    eng = sc.Engine(grid=8, backend="cpu", keep_labels=False)
    eng.integrate("uniform", [[1.0, 1.0]])
    with pytest.raises(ValueError, match="keep_labels"):
        eng.labels()


def test_sample_density_matches_values():
    eng = sc.Engine(world=WORLD, grid=GRID, backend="cpu")
    grid = eng.sample_density(SPEC)
    assert grid.shape == (GRID[1], GRID[0]) and grid.dtype == np.float32
    np.testing.assert_allclose(grid, psi_numpy(WORLD, GRID).astype(np.float32), rtol=1e-6)
