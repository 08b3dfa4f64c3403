"""fds_core.maps: the world frame on hand-made maps, nav2's pixel semantics, the rectangles' exactness,
the robot radius, the octile optimum, the generators, the shipped presets and a real SLAM map."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from fds_core import maps
from fds_core.maps import generate, octile
from fds_core.maps.grid import OccupancyGrid
from fds_core.maps.images import Thresholds, encode_pgm

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data" / "maps"


def _ros(tmp_path: Path, pixels: np.ndarray | bytes, name: str = "m", **fields: object) -> Path:
    """A map.yaml + image in tmp_path; ``pixels`` a grey uint8 array (written as PGM) or PNG bytes."""
    if isinstance(pixels, bytes):
        image = f"{name}.png"
        (tmp_path / image).write_bytes(pixels)
    else:
        image = f"{name}.pgm"
        (tmp_path / image).write_bytes(encode_pgm(pixels))
    doc = {"image": image, "resolution": 0.5, "origin": [1.0, 2.0, 0.0], "negate": 0}
    doc.update({"occupied_thresh": 0.65, "free_thresh": 0.196})
    doc.update(fields)
    text = "".join(f"{k}: {v}\n" for k, v in doc.items() if v is not None)
    p = tmp_path / f"{name}.yaml"
    p.write_text(text)
    return p


def _png(array: np.ndarray, mode: str) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(np.asarray(array, dtype=np.uint8), mode=mode).save(buf, format="PNG")
    return buf.getvalue()


def _rect_set(centres: np.ndarray, sizes: np.ndarray) -> set[tuple[float, ...]]:
    return {tuple(round(float(v), 9) for v in (*c, *s)) for c, s in zip(centres, sizes, strict=True)}


# --- the world frame, on maps whose cells' spans are computed by hand ---------------------------------


def test_ros_frame_on_a_hand_made_map(tmp_path: Path) -> None:
    # 3 × 2 pixels, row 0 the image's top: occupied (0, 0) and (2, 1), unknown (2, 0), the rest free.
    pixels = np.array([[0, 254, 205], [254, 254, 0]], dtype=np.uint8)
    g = maps.read_ros_map(_ros(tmp_path, pixels))
    assert (g.width, g.height, g.resolution, g.origin, g.frame) == (3, 2, 0.5, (1.0, 2.0), "map")
    # origin + [col, col+1]·res × origin + [H−1−row, H−row]·res, H = 2:
    assert g.cell_bounds(0, 0) == (1.0, 2.5, 1.5, 3.0)
    assert g.cell_bounds(2, 1) == (2.0, 2.0, 2.5, 2.5)
    assert g.extent == (1.0, 2.0, 2.5, 3.0)
    assert g.cell_of(1.1, 2.9) == (0, 0) and g.cell_of(2.4, 2.1) == (2, 1) and g.cell_of(0.9, 2.5) is None
    assert g.blocked_at(1.25, 2.75) is True and g.blocked_at(1.25, 2.25) is False
    assert g.occupied.tolist() == [[True, False, True], [False, False, True]]  # unknown blocked
    assert g.unknown.tolist() == [[False, False, True], [False, False, False]]
    # Blocked: x [1, 1.5] × y [2.5, 3] and the column x [2, 2.5] × y [2, 3] (unknown above occupied).
    assert _rect_set(*maps.rectangles(g)) == {(1.25, 2.75, 0.5, 0.5), (2.25, 2.5, 0.5, 1.0)}
    free = maps.read_ros_map(tmp_path / "m.yaml", unknown="free")
    assert _rect_set(*maps.rectangles(free)) == {(1.25, 2.75, 0.5, 0.5), (2.25, 2.25, 0.5, 0.5)}
    assert np.array_equal(g.with_unknown_free().occupied, free.occupied)


def test_movingai_frame_on_a_hand_made_map(tmp_path: Path) -> None:
    p = tmp_path / "tiny.map"
    p.write_text("type octile\nheight 2\nwidth 3\nmap\n@..\n.T.\n")
    g = maps.read_movingai(p)
    assert (g.width, g.height, g.resolution, g.origin, g.frame) == (3, 2, 1.0, (0.0, 0.0), "cells")
    # cell (col, row) spans [col, col+1] × [H−1−row, H−row]
    assert g.cell_bounds(0, 0) == (0.0, 1.0, 1.0, 2.0)
    assert g.cell_bounds(1, 1) == (1.0, 0.0, 2.0, 1.0)
    assert _rect_set(*maps.rectangles(g)) == {(0.5, 1.5, 1.0, 1.0), (1.5, 0.5, 1.0, 1.0)}
    assert g.cell_of(0.5, 1.5) == (0, 0) and g.cell_of(1.5, 0.5) == (1, 1)


def test_image_with_resolution_and_origin(tmp_path: Path) -> None:
    rgb = np.full((2, 2, 3), 255, dtype=np.uint8)
    rgb[1, 0] = 0  # bottom-left pixel black
    p = tmp_path / "plan.png"
    p.write_bytes(_png(rgb, "RGB"))
    g = maps.read_image_map(p, resolution=0.1, origin=(-1.0, -1.0))
    assert g.occupied.tolist() == [[False, False], [True, False]]
    c, s = maps.rectangles(g)
    assert np.allclose(c, [[-0.95, -0.95]]) and np.allclose(s, [[0.1, 0.1]])
    assert maps.load_map(p, resolution=0.1, origin=(-1.0, -1.0)).occupied.tolist() == g.occupied.tolist()


def test_movingai_terrain_letters(tmp_path: Path) -> None:
    g = maps.parse_movingai("type octile\r\nheight 1\r\nwidth 7\r\nmap\r\n.GS@OTW\r\n", "t.map")
    assert g.occupied.tolist() == [[False, False, False, True, True, True, True]]


# --- nav2 map_io's reading of pixels ------------------------------------------------------------------


def _one_pixel(tmp_path: Path, pixel: bytes, **fields: object) -> OccupancyGrid:
    return maps.read_ros_map(_ros(tmp_path, pixel, **fields))


def _kind(g: OccupancyGrid, col: int = 0) -> str:
    return "unknown" if g.unknown[0, col] else ("occupied" if g.occupied[0, col] else "free")


@pytest.mark.parametrize(
    ("value", "fields", "expect"),
    [
        (0, {}, "occupied"),  # p = 1
        (254, {}, "free"),  # p = 1/255
        (205, {}, "unknown"),  # p = 50/255 = 0.19608 > 0.196: map_saver's unknown grey stays unknown
        (205, {"free_thresh": 0.25}, "free"),
        (89, {}, "occupied"),  # p = 166/255 = 0.651
        (90, {}, "unknown"),  # p = 165/255 = 0.647
        (0, {"occupied_thresh": 1.0}, "occupied"),  # p = 1 ≥ 1: the comparison includes the threshold
        (255, {"free_thresh": 0.0}, "free"),  # p = 0 ≤ 0
    ],
)
def test_trinary_thresholds(tmp_path: Path, value: int, fields: dict[str, float], expect: str) -> None:
    g = maps.read_ros_map(_ros(tmp_path, np.array([[value]], dtype=np.uint8), **fields))
    assert _kind(g) == expect


def test_negate_swaps_black_and_white(tmp_path: Path) -> None:
    g = maps.read_ros_map(_ros(tmp_path, np.array([[0, 255]], dtype=np.uint8), negate=1))
    assert g.occupied.tolist() == [[False, True]] and not g.unknown.any()


def test_colour_is_read_by_its_luma(tmp_path: Path) -> None:
    # Pure green: luma 0.587·255 = 150 → p = 0.41, unknown; pure blue: luma 29 → p = 0.886, occupied.
    # (The plain mean of the channels, 85, would make both occupied.)
    g = _one_pixel(tmp_path, _png(np.array([[[0, 255, 0], [0, 0, 255]]]), "RGB"))
    assert (_kind(g, 0), _kind(g, 1)) == ("unknown", "occupied")


@pytest.mark.parametrize(
    ("rgba", "expect"),
    [
        ((0, 0, 0, 255), "occupied"),
        ((255, 255, 255, 255), "free"),
        ((0, 0, 0, 254), "unknown"),  # not fully opaque: unknown, whatever its colour
        ((255, 255, 255, 0), "unknown"),
    ],
)
def test_a_transparent_pixel_is_unknown(tmp_path: Path, rgba: tuple[int, ...], expect: str) -> None:
    assert _kind(_one_pixel(tmp_path, _png(np.array([[rgba]]), "RGBA"))) == expect


def test_scale_mode(tmp_path: Path) -> None:
    # black; mid-grey (a cost between the thresholds: free to the costmap); grey 90 just under the
    # occupied threshold, p = 0.647 < 0.648, whose cost (0.647 − 0.196)/(0.648 − 0.196)·100 = 99.8
    # rounds to 100 (lethal); transparent white.
    px = np.array([[[0, 0, 0, 255], [128, 128, 128, 255], [90, 90, 90, 255], [255, 255, 255, 254]]])
    g = _one_pixel(tmp_path, _png(px, "RGBA"), mode="scale", occupied_thresh=0.648)
    assert (g.occupied & ~g.unknown).tolist() == [[True, False, True, False]]
    assert g.unknown.tolist() == [[False, False, False, True]]


def test_raw_mode(tmp_path: Path) -> None:
    g = maps.read_ros_map(_ros(tmp_path, np.array([[100, 50, 0, 101, 255]], dtype=np.uint8), mode="raw"))
    assert g.unknown.tolist() == [[False, False, False, True, True]]
    assert g.occupied.tolist() == [[True, False, False, True, True]]  # unknown blocked by default


def test_sixteen_bit_pgm(tmp_path: Path) -> None:
    (tmp_path / "m.pgm").write_bytes(b"P5\n2 1\n65535\n" + np.array([0, 65535], dtype=">u2").tobytes())
    (tmp_path / "m.yaml").write_text(
        "image: m.pgm\nresolution: 1\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.2\n"
    )
    assert maps.read_ros_map(tmp_path / "m.yaml").occupied.tolist() == [[True, False]]


def test_ascii_pgm_and_grey_alpha_png(tmp_path: Path) -> None:
    (tmp_path / "a.pgm").write_bytes(b"P2\n# a comment\n2 1\n255\n0 254\n")
    assert maps.read_image_map(tmp_path / "a.pgm").occupied.tolist() == [[True, False]]
    p = tmp_path / "la.png"
    p.write_bytes(_png(np.array([[[255, 0], [255, 255]]]), "LA"))
    g = maps.read_image_map(p, thresholds=Thresholds(0.65, 0.25))
    assert g.unknown.tolist() == [[True, False]]


# --- rectangles: their union is the occupied cells, exactly ------------------------------------------


@settings(max_examples=150, deadline=None)
@given(
    st.integers(1, 24),
    st.integers(1, 24),
    st.floats(0.0, 1.0),
    st.integers(0, 2**31),
    st.sampled_from([1.0, 0.05, 0.3]),
)
def test_rectangles_tile_random_grids_exactly(w: int, h: int, density: float, seed: int, res: float) -> None:
    occ = np.random.default_rng(seed).random((h, w)) < density
    g = OccupancyGrid(occ, res, (-1.5, 3.25))
    c, s = maps.rectangles(g)
    assert maps.covers_exactly(g, c, s)
    cells = maps.rectangle_cells(occ)
    areas = (cells[:, 2] - cells[:, 0]) * (cells[:, 3] - cells[:, 1])
    assert areas.sum() == occ.sum()  # disjoint: the areas add up to the cells
    assert len(c) <= max(occ.sum(), 0)
    if len(c):  # the checker can fail: without one rectangle, or with one moved by half a cell
        assert not maps.covers_exactly(g, c[1:], s[1:])
        moved = c.copy()
        moved[0, 0] += res / 2
        assert not maps.covers_exactly(g, moved, s)


@pytest.mark.parametrize(
    "make",
    [generate.random_map, generate.room_map, generate.maze_map, generate.warehouse_map, generate.room_corridor_map],
)
@pytest.mark.parametrize("size", [(8, 8), (32, 32), (64, 48), (256, 256)])
def test_rectangles_tile_every_generated_map(make, size: tuple[int, int]) -> None:  # type: ignore[no-untyped-def]
    g = make(*size, seed=11)
    c, s = maps.rectangles(g)
    assert maps.covers_exactly(g, c, s)
    assert 0 < len(c) < g.occupied.sum() or g.occupied.sum() <= 1


# --- the robot radius ------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 14), st.integers(1, 14), st.integers(0, 2**31), st.floats(0.0, 4.0), st.sampled_from([1.0, 0.25]))
def test_clearance_blocked_is_the_exact_disc_distance(w: int, h: int, seed: int, r_cells: float, res: float) -> None:
    occ = np.random.default_rng(seed).random((h, w)) < 0.15
    g = OccupancyGrid(occ, res, (0.5, -2.0))
    radius = r_cells * res
    blocked = maps.clearance_blocked(g, radius)
    for row in range(h):
        for col in range(w):
            d = maps.distance_to_blocked(g, *g.cell_center(col, row))
            assert blocked[row, col] == (occ[row, col] or d < radius - 1e-12) or abs(d - radius) < 1e-9


def test_clearance_blocked_by_hand() -> None:
    occ = np.zeros((5, 5), dtype=bool)
    occ[2, 2] = True
    g = OccupancyGrid(occ)
    # A neighbour's centre is 0.5 from the square's side, a diagonal one √0.5 ≈ 0.707 from its corner.
    assert maps.clearance_blocked(g, 0.5).sum() == 1  # touching fits
    assert maps.clearance_blocked(g, 0.6).sum() == 5
    assert maps.clearance_blocked(g, 0.75).sum() == 9
    assert maps.clearance_blocked(g, 1.5).sum() == 9  # (0, ±2) and (±2, 0) are 1.5 from a side: touching
    assert maps.clearance_blocked(g, 1.51).sum() == 9 + 4
    assert maps.clearance_blocked(g, 1.6).sum() == 13 + 8  # (±1, ±2) and (±2, ±1): √(0.5² + 1.5²) ≈ 1.58


# --- the octile optimum ------------------------------------------------------------------------------


def _grid(rows: list[str], res: float = 1.0) -> OccupancyGrid:
    return OccupancyGrid(np.array([[ch == "#" for ch in row] for row in rows]), res)


def test_octile_lengths_by_hand(octile_engine: str) -> None:
    open5 = _grid(["....."] * 5, res=0.5)
    p = maps.octile_path_cells(open5, (0, 4), (4, 0))
    assert p.length == pytest.approx(4 * math.sqrt(2) * 0.5) and len(p.cells) == 5
    p = maps.octile_path_cells(open5, (0, 0), (4, 1))
    assert p.length == pytest.approx((3 + math.sqrt(2)) * 0.5)
    # No corner cut: (0,1) → (1,0) passes between (0,0) free and (1,1) blocked, so it goes round.
    corner = _grid(["..", ".#"])
    assert maps.octile_path_cells(corner, (0, 1), (1, 0)).length == pytest.approx(2.0)
    wall = _grid(["....", ".##.", ".##.", "...."])
    # Round the block's top: every diagonal there would cut one of its corners, so 6 straight moves.
    assert maps.octile_path_cells(wall, (0, 1), (3, 2)).length == pytest.approx(6.0)
    ring = _grid([".....", ".###.", ".....", "....."])
    # Under the bar: (0,1) → (0,2) may not go diagonally to (1,2)'s right, as (1,1) is blocked, so
    # 1 down, 4 along row 2 (or row 0 above), 1 up: 6.
    assert maps.octile_path_cells(ring, (0, 1), (4, 1)).length == pytest.approx(6.0)
    # (0,3) to (4,2): 3 straight + 1 diagonal; then (4,2) → (4,0) straight, as (3,1) is blocked: 5 + √2.
    assert maps.octile_path_cells(ring, (0, 3), (4, 0)).length == pytest.approx(5 + math.sqrt(2))
    shut = _grid([".#.", ".#.", ".#."])
    p = maps.octile_path_cells(shut, (0, 0), (2, 2))
    assert p.length == math.inf and p.cells == [] and not p.found


def test_octile_radius_by_hand(octile_engine: str) -> None:
    corridor = _grid(["#...#"] * 6)
    # Column 2's centres are 1.5 from both walls, columns 1 and 3's 0.5.
    p = maps.octile_path_cells(corridor, (1, 0), (3, 5), radius=0.0)
    assert p.length == pytest.approx(3 + 2 * math.sqrt(2))
    p = maps.octile_path_cells(corridor, (2, 0), (2, 5), radius=1.5)  # touching both walls fits
    assert p.length == pytest.approx(5.0) and all(c == 2 for c, _ in p.cells)
    assert not maps.octile_path_cells(corridor, (2, 0), (2, 5), radius=1.51).found
    assert not maps.octile_path_cells(corridor, (1, 0), (2, 5), radius=1.0).found  # start too near the wall


def test_octile_world_points_and_outside() -> None:
    g = _grid(["...."] * 3, res=0.5)
    p = maps.octile_path(g, (0.25, 1.25), (1.75, 0.25))
    assert p.cells[0] == (0, 0) and p.cells[-1] == (3, 2) and p.length == pytest.approx((1 + 2 * math.sqrt(2)) * 0.5)
    with pytest.raises(maps.MapError, match="goal"):
        maps.octile_path(g, (0.25, 0.25), (5.0, 0.25))


def _point_box(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return float(np.hypot(*d))


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0))
    return float(np.hypot(*(a + t * ab - p)))


def _segment_box_distance(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Exact distance between segment ab and box [lo, hi]: 0 if they meet (Liang–Barsky clipping), else
    the least of the ends' distances to the box and the box's corners' distances to the segment."""
    t0, t1, d = 0.0, 1.0, b - a
    meets = True
    for k in (0, 1):
        if d[k] == 0:
            meets = meets and lo[k] <= a[k] <= hi[k]
        else:
            ta, tb = (lo[k] - a[k]) / d[k], (hi[k] - a[k]) / d[k]
            t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
    if meets and t0 <= t1:
        return 0.0
    corners = [np.array(c) for c in ((lo[0], lo[1]), (hi[0], lo[1]), (lo[0], hi[1]), (hi[0], hi[1]))]
    return min(_point_box(a, lo, hi), _point_box(b, lo, hi), *(_point_segment(c, a, b) for c in corners))


def test_segment_box_distance_by_hand() -> None:
    lo, hi = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    assert _segment_box_distance(np.array([-1.0, 0.5]), np.array([2.0, 0.5]), lo, hi) == 0.0
    assert _segment_box_distance(np.array([-1.0, 2.0]), np.array([2.0, 2.0]), lo, hi) == pytest.approx(1.0)
    # the diagonal x + y = 3 passes √2/2 from the corner (1, 1), between its ends
    assert _segment_box_distance(np.array([3.0, 0.0]), np.array([0.0, 3.0]), lo, hi) == pytest.approx(math.sqrt(0.5))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31), st.floats(0.0, 1.6))
def test_octile_paths_are_valid_and_keep_the_disc_clear(seed: int, radius: float) -> None:
    rng = np.random.default_rng(seed)
    g = OccupancyGrid(rng.random((12, 12)) < 0.2)
    free = np.argwhere(~maps.clearance_blocked(g, radius))
    if len(free) < 2:
        return
    (sr, sc), (tr, tc) = free[rng.integers(len(free), size=2)]
    compiled = maps.octile_path_cells(g, (int(sc), int(sr)), (int(tc), int(tr)), radius)
    python = octile.OctilePath(*_python(g, (int(sc), int(sr)), (int(tc), int(tr)), radius))
    assert compiled.length == pytest.approx(python.length) or compiled.length == python.length == math.inf
    if not compiled.found:
        return
    total = 0.0
    boxes = [(np.array(g.cell_bounds(c, r)[:2]), np.array(g.cell_bounds(c, r)[2:])) for r, c in np.argwhere(g.occupied)]
    for (c0, r0), (c1, r1) in zip(compiled.cells, compiled.cells[1:], strict=False):
        assert max(abs(c1 - c0), abs(r1 - r0)) == 1
        assert not g.occupied[r0, c1] and not g.occupied[r1, c0]  # no corner cut
        total += math.hypot(c1 - c0, r1 - r0)
        a, b = np.array(g.cell_center(c0, r0)), np.array(g.cell_center(c1, r1))
        assert all(_segment_box_distance(a, b, lo, hi) >= radius - 1e-9 for lo, hi in boxes)
    assert total == pytest.approx(compiled.length)


def _python(g: OccupancyGrid, s: tuple[int, int], t: tuple[int, int], radius: float) -> tuple[float, list]:
    blocked = maps.clearance_blocked(g, radius)
    if blocked[s[1], s[0]] or blocked[t[1], t[0]]:
        return math.inf, []
    length, _ = octile._astar_py(blocked, s[1] * g.width + s[0], t[1] * g.width + t[0])
    return length * g.resolution, []


# --- generators, presets, the SLAM-like map, a real SLAM map -----------------------------------------


@pytest.mark.parametrize("make", [generate.random_map, generate.room_map, generate.maze_map, generate.warehouse_map])
def test_generators_are_seeded(make) -> None:  # type: ignore[no-untyped-def]
    a, b, c = make(40, 30, seed=3), make(40, 30, seed=3), make(40, 30, seed=4)
    assert a.occupied.shape == (30, 40)
    assert np.array_equal(a.occupied, b.occupied) and not np.array_equal(a.occupied, c.occupied)


@pytest.mark.parametrize(
    "make", [generate.room_map, generate.maze_map, generate.warehouse_map, generate.room_corridor_map]
)
def test_structured_maps_are_connected(make) -> None:  # type: ignore[no-untyped-def]
    g = make(48, 40, seed=5)
    free = np.argwhere(~g.occupied)
    (sr, sc), (tr, tc) = free[0], free[-1]
    assert maps.octile_path_cells(g, (int(sc), int(sr)), (int(tc), int(tr))).found


def test_slam_like_map_is_written_and_read(tmp_path: Path) -> None:
    y = generate.slam_like_map(tmp_path / "slam.yaml", 160, 120, seed=2)
    g = maps.read_ros_map(y)
    assert (g.width, g.height, g.resolution) == (160, 120, 0.05)
    assert g.unknown[0, 0] and g.unknown.sum() > 0.2 * g.occupied.size  # unknown outside the walls
    true_occ = g.occupied & ~g.unknown
    assert 0 < true_occ.sum() < 0.3 * g.occupied.size
    assert (~g.occupied).sum() > 0.3 * g.occupied.size
    y2 = generate.slam_like_map(tmp_path / "again.yaml", 160, 120, seed=2)
    assert y2.with_suffix(".pgm").read_bytes() == y.with_suffix(".pgm").read_bytes()
    c, s = maps.rectangles(g)
    assert maps.covers_exactly(g, c, s)


def test_presets_are_the_generators_output(tmp_path: Path) -> None:
    shipped = ROOT / "static" / "maps"
    for p in generate.write_presets(tmp_path):
        assert p.read_bytes() == (shipped / p.name).read_bytes(), p.name
    for name in generate.PRESETS:
        g = maps.load_map(shipped / name)
        assert g.width <= 128 and g.height <= 128
        c, s = maps.rectangles(g)
        assert maps.covers_exactly(g, c, s) and len(c) < 100
    assert sorted(maps.map_presets()) == ["office", "warehouse"]
    assert maps.map_presets()["office"] == maps.MAP_PRESET_DIR / "office.yaml"
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert '"maps/*"' in pyproject and '"fds_core.maps"' in pyproject  # installed with the package


def test_a_real_slam_map() -> None:
    # nav2_bringup's tb3_sandbox map (Apache-2.0; see tests/data/maps/README.md).
    g = maps.read_ros_map(DATA / "tb3_sandbox.yaml")
    assert (g.width, g.height, g.resolution, g.origin) == (384, 384, 0.05, (-10.0, -10.0))
    assert int((g.occupied & ~g.unknown).sum()) == 870 and int(g.unknown.sum()) == 138683
    c, s = maps.rectangles(g)
    assert maps.covers_exactly(g, c, s) and len(c) == 172
    free = g.with_unknown_free()
    c, s = maps.rectangles(free)
    assert maps.covers_exactly(free, c, s) and len(c) == 221
    # The image's bottom-left corner is the origin: the map spans [-10, 9.2] in x and y.
    assert g.extent == pytest.approx((-10.0, -10.0, 9.2, 9.2))
    # docs/maps.md's worked example: a TurtleBot3 Burger's radius, and the octile optimum across the arena.
    assert int(maps.clearance_blocked(g, 0.105).sum() - g.occupied.sum()) == 1304
    lengths = [maps.octile_path(g, (-2.0, 0.0), (2.0, 0.0), radius=r).length for r in (0.0, 0.105, 0.2)]
    assert [round(v, 3) for v in lengths] == [4.166, 4.249, 4.331]
