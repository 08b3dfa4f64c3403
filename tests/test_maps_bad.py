"""Bad map files: each a MapError (a ScenarioError) whose one-line message names the file and the field."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from fds_core import maps
from fds_core.maps import _files
from fds_core.maps.grid import OccupancyGrid
from fds_core.maps.images import encode_pgm
from fds_core.scenario import ScenarioError

GOOD_YAML = (
    "image: m.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
)


def _error(fn, *args, **kwargs) -> str:  # type: ignore[no-untyped-def]
    with pytest.raises(maps.MapError) as info:
        fn(*args, **kwargs)
    msg = str(info.value)
    assert "\n" not in msg and msg.strip() == msg and len(msg) < 200
    return msg


def test_map_error_is_a_scenario_error() -> None:
    assert issubclass(maps.MapError, ScenarioError)


def _yaml_dir(tmp_path: Path, yaml_text: str, pgm: bytes | None = None) -> Path:
    (tmp_path / "m.pgm").write_bytes(encode_pgm(np.full((4, 4), 254, np.uint8)) if pgm is None else pgm)
    p = tmp_path / "m.yaml"
    p.write_text(yaml_text)
    return p


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (("resolution: 0.05\n", ""), "resolution: missing"),
        (("resolution: 0.05", "resolution: 0"), "resolution must be > 0"),
        (("resolution: 0.05", "resolution: -0.1"), "resolution must be > 0"),
        (("resolution: 0.05", "resolution: fast"), "resolution must be a number"),
        (("resolution: 0.05", "resolution: .nan"), "resolution must be a number"),
        (("image: m.pgm\n", ""), "image: missing"),
        (("image: m.pgm", "image: gone.pgm"), "image: no file 'gone.pgm'"),
        (("image: m.pgm", "image: [1, 2]"), "image: must be a file name"),
        (("origin: [0.0, 0.0, 0.0]", "origin: [0.0]"), "origin must be [x, y, yaw]"),
        (("origin: [0.0, 0.0, 0.0]", "origin: [0.0, 0.0, 0.5]"), "origin: a rotated map"),
        (("origin: [0.0, 0.0, 0.0]\n", ""), "origin: missing"),
        (("occupied_thresh: 0.65", "occupied_thresh: 1.5"), "occupied_thresh must be between 0 and 1"),
        (("free_thresh: 0.196\n", ""), "free_thresh: missing"),
        (("free_thresh: 0.196", "free_thresh: 0.7"), "free_thresh (0.7) must be below occupied_thresh"),
        (("negate: 0", "negate: 2"), "negate must be 0 or 1"),
        (("negate: 0", "negate: 0\nmode: fancy"), "mode must be one of trinary, scale, raw"),
    ],
)
def test_bad_yaml_fields(tmp_path: Path, edit: tuple[str, str], field: str) -> None:
    p = _yaml_dir(tmp_path, GOOD_YAML.replace(*edit))
    msg = _error(maps.read_ros_map, p)
    assert msg.startswith("m.yaml: ") and field in msg, msg


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        ("just a string", "a map.yaml is a mapping"),
        ("image: [unclosed\n", "not valid YAML (line"),
        (b"\xff\xfe\x00", "not UTF-8"),
    ],
)
def test_yaml_that_is_not_a_map_yaml(tmp_path: Path, text: str | bytes, expect: str) -> None:
    p = tmp_path / "m.yaml"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    assert expect in _error(maps.read_ros_map, p)


def test_good_yaml_reads(tmp_path: Path) -> None:
    g = maps.read_ros_map(_yaml_dir(tmp_path, GOOD_YAML))
    assert (g.width, g.height, g.resolution) == (4, 4, 0.05) and not g.occupied.any()


@pytest.mark.parametrize(
    ("data", "expect"),
    [
        (b"P5\n4 4\n255\n" + bytes(5), "m.pgm: cannot read the image"),  # truncated
        (b"P5\n4 4\n", "m.pgm: cannot read the image"),  # header cut short
        (b"GIF89a\x01\x00\x01\x00", "m.pgm: not a PGM or PNG image"),
        (b"\xff\xd8\xff\xe0JFIF", "m.pgm: not a PGM or PNG image"),
        (b"P6\n1 1\n255\n\x00\x00\x00", "m.pgm: not a PGM or PNG image"),  # colour PPM, not PGM
        (b"\x89PNG\r\n\x1a\n" + bytes(20), "m.pgm: cannot read the image"),
        (b"P5\n3000 3000\n255\n" + bytes(10), "m.pgm: map is 3000 × 3000 cells, larger than 2048 × 2048"),
    ],
)
def test_bad_images(tmp_path: Path, data: bytes, expect: str) -> None:
    p = _yaml_dir(tmp_path, GOOD_YAML, pgm=data)
    assert expect in _error(maps.read_ros_map, p)


def test_png_over_the_size_limit(tmp_path: Path) -> None:
    buf = io.BytesIO()
    Image.new("L", (2049, 1), 255).save(buf, format="PNG")
    (tmp_path / "wide.png").write_bytes(buf.getvalue())
    assert "2049 × 1 cells, larger than 2048 × 2048" in _error(maps.read_image_map, tmp_path / "wide.png")
    Image.new("L", (2048, 2), 255).save(tmp_path / "ok.png")
    assert maps.read_image_map(tmp_path / "ok.png").width == 2048


def test_image_resolution_must_be_positive(tmp_path: Path) -> None:
    Image.new("L", (2, 2), 255).save(tmp_path / "a.png")
    assert "resolution must be > 0" in _error(maps.read_image_map, tmp_path / "a.png", resolution=0.0)
    assert "resolution must be > 0" in _error(maps.read_image_map, tmp_path / "a.png", resolution=-1.0)


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        ("type octile\nheight 3\nwidth 2\nmap\n..\n..\n", "t.map: map: 2 rows, height says 3 (file truncated)"),
        ("type octile\nheight 1\nwidth 2\nmap\n..\n..\n", "t.map: map: 2 rows, height says 1 (file too long)"),
        ("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", "t.map: map row 1: 2 cells, width says 3"),
        ("type octile\nheight 1\nwidth 2\n", "t.map: header: 'map' missing"),
        ("type octile\nheight 1\nmap\n..\n", "t.map: header: 'width' missing"),
        ("type grid\nheight 1\nwidth 2\nmap\n..\n", "t.map: type must be octile, not 'grid'"),
        ("type octile\nheight x\nwidth 2\nmap\n..\n", "t.map: height must be a whole number ≥ 1, not 'x'"),
        ("type octile\nheight 0\nwidth 2\nmap\n", "t.map: height must be a whole number ≥ 1"),
        ("type octile\nheight 1\nwidth 2\nmap\n.?\n", "t.map: map row 0 column 1: unknown terrain '?'"),
        ("hello\n", "t.map: line 1: expected 'type', 'height', 'width' or 'map'"),
        ("type octile\nheight 2049\nwidth 2\nmap\n", "t.map: map is 2 × 2049 cells, larger than 2048 × 2048"),
        ("", "t.map: empty file"),
    ],
)
def test_bad_movingai(tmp_path: Path, text: str, expect: str) -> None:
    p = tmp_path / "t.map"
    p.write_text(text)
    assert expect in _error(maps.read_movingai, p)


def test_movingai_that_is_not_ascii(tmp_path: Path) -> None:
    p = tmp_path / "t.map"
    p.write_bytes(b"type octile\nheight 1\nwidth 1\n\xff\n")
    assert "not ASCII" in _error(maps.read_movingai, p)


def test_not_regular_files(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.map"
    os.mkfifo(fifo)  # opening it for reading would block: the reader must not
    assert "pipe.map: a FIFO (named pipe), not a regular file" in _error(maps.read_movingai, fifo)
    assert "null: a device, not a regular file" in _error(maps.read_movingai, "/dev/null")
    (tmp_path / "d.yaml").mkdir()
    assert "d.yaml: a folder" in _error(maps.read_ros_map, tmp_path / "d.yaml")
    assert "nothing.map: no such .map file" in _error(maps.read_movingai, tmp_path / "nothing.map")
    (tmp_path / "m.pgm").symlink_to(fifo)  # a map.yaml naming a FIFO through a link
    (tmp_path / "m.yaml").write_text(GOOD_YAML)
    assert "m.pgm: a FIFO (named pipe), not a regular file" in _error(maps.read_ros_map, tmp_path / "m.yaml")


def test_size_caps(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    big = tmp_path / "big.map"
    with big.open("wb") as f:  # sparse: over the cap without writing it
        f.truncate(_files.MAX_MOVINGAI_BYTES + 1)
    assert "big.map: file is larger than 4 MB" in _error(maps.read_movingai, big)
    p = tmp_path / "m.yaml"
    p.write_text(GOOD_YAML + "#" * _files.MAX_YAML_BYTES)
    assert "m.yaml: file is larger than 64 kB" in _error(maps.read_ros_map, p)
    exact = tmp_path / "exact.bin"
    exact.write_bytes(b"x" * 10)
    assert _files.read_bounded(exact, 10) == b"x" * 10
    assert "larger than" in _error(_files.read_bounded, exact, 9)


def test_unknown_extension_and_bad_grids(tmp_path: Path) -> None:
    (tmp_path / "m.txt").write_text("x")
    assert "m.txt: not a map file" in _error(maps.load_map, tmp_path / "m.txt")
    assert "larger than 2048 × 2048" in _error(OccupancyGrid, np.zeros((1, 2049), bool))
    assert "resolution must be > 0" in _error(OccupancyGrid, np.zeros((2, 2), bool), 0.0)
    assert "non-empty 2-D grid" in _error(OccupancyGrid, np.zeros((0, 3), bool))


def test_bad_radius() -> None:
    g = OccupancyGrid(np.zeros((3, 3), bool))
    assert "radius must be ≥ 0, not -0.1" in _error(maps.clearance_blocked, g, -0.1)
    assert "radius must be ≥ 0, not nan" in _error(maps.octile_path_cells, g, (0, 0), (2, 2), float("nan"))
