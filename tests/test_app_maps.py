"""Maps in the visualiser (issue 21, item 5), on a real viser server with real websocket clients (no browser):
uploads read into a scenario on the map (a ROS map as a .zip or as its YAML then its image, a MovingAI .map,
a bare image), bad uploads refused with the reader's message and the scene unchanged, the cells drawn as one
texture, the ends refused in a blocked cell, the robot's radius, the map presets, and each tab's own grids.

The maps are made here, small enough that their cells are known by hand.
"""

from __future__ import annotations

import gc
import io
import json
import re
import struct
import weakref
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from support import free_port, wait_for
from viser import UploadedFile
from wire import WireClient

from app import edits, mapdraw
from app.mapload import MapUploads
from app.panels.maps import radius_limits
from app.panels.scenario import all_presets
from app.server import App
from fds_core import maps
from fds_core.maps.grid import OccupancyGrid
from fds_core.maps.images import encode_pgm
from fds_core.mapscene import MapHolder, MapSpec
from fds_core.scenario import MAX_FILE_BYTES, ScenarioError, load_scenario, parse_scenario_text

# A 20 × 10 MovingAI map: a wall down columns 9–10 with a gap in rows 4–5 (counted from the top).
# Cell (col, row) spans [col, col + 1] × [9 − row, 10 − row], so the wall is x ∈ [9, 11], the gap y ∈ [4, 6].
ROWS = ["." * 9 + ("." if r in (4, 5) else "@") * 2 + "." * 9 for r in range(10)]
GAP_MAP = "type octile\nheight 10\nwidth 20\nmap\n" + "\n".join(ROWS) + "\n"
WALL = (10.0, 8.5)  # inside the wall (column 10, row 1)

# A 12 × 8 ROS map at 0.25 m, origin (-1, -1): occupied (0) down column 6, unknown (205) in the top row.
ROS_YAML = "image: room.pgm\nresolution: 0.25\norigin: [-1.0, -1.0, 0.0]\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"


def _room_pixels() -> np.ndarray:
    px = np.full((8, 12), 254, np.uint8)
    px[:, 6] = 0
    px[3:5, 6] = 254  # a door
    px[0, :] = 205
    return px


ROOM_PGM = encode_pgm(_room_pixels())


def _zip(files: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, body in files.items():
            z.writestr(name, body)
    return buf.getvalue()


def _png(px: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(px, mode="L").save(buf, format="PNG")
    return buf.getvalue()


@pytest.fixture(scope="module")
def app():
    a = App(load_scenario("paper-static"), "127.0.0.1", free_port(), max_sessions=3)
    yield a
    a.stop()


@pytest.fixture
def tab(app):
    c = WireClient(app.port)
    try:
        assert wait_for(lambda: len(app.sessions) == 1)
        s = next(iter(app.sessions.values()))
        assert wait_for(lambda: s.latest is not None and s.latest.done)
        yield c, s
    finally:
        c.close()
        assert wait_for(lambda: len(app.sessions) == 0)


def planned(s: Any) -> bool:
    return s.latest is not None and s.latest.done and s.latest.scenario == s.scenario


def upload(s: Any, name: str, body: bytes | str) -> None:
    s.load_file(UploadedFile(name, body.encode() if isinstance(body, str) else body))


def surface_glb(s: Any) -> dict[str, Any]:
    """The JSON of the landscape's GLB as sent to the browser, and its size in bytes (``"bytes"``)."""
    handle = s.client.scene._handle_from_node_name["/surface"]
    data = handle._impl.props.glb_data
    n = struct.unpack("<I", data[12:16])[0]
    return {**json.loads(data[20 : 20 + n]), "bytes": len(data)}


# -- uploads -----------------------------------------------------------------------------------------
def test_a_movingai_map_upload_is_a_scenario_on_the_map_drawn_as_one_texture(tab) -> None:
    _, s = tab
    upload(s, "gap.map", GAP_MAP)
    sc = s.scenario
    assert s.error == "" and sc.map is not None and sc.name == "gap"
    g = sc.map.grid
    assert (g.width, g.height, g.resolution) == (20, 10, 1.0)
    assert (sc.bounds.xmin, sc.bounds.xmax, sc.bounds.ymin, sc.bounds.ymax) == (0, 20, 0, 10)
    assert int(g.occupied.sum()) == 16 and g.blocked_at(*WALL) and not g.blocked_at(10.0, 5.0)
    for p in (sc.start, sc.goal):
        assert not g.blocked_at(*p)
    assert "from file gap.map" in s.scenario_panel.name_md.content
    assert "gap.map**: 20 × 10 cells of 1, 2 rectangles" in s.scenario_panel.maps.info_md.content
    assert wait_for(lambda: planned(s))
    assert s.latest.collision_free, "through the gap"
    glb = surface_glb(s)
    prim = glb["meshes"][0]["primitives"][0]
    assert {"POSITION", "COLOR_0", "TEXCOORD_0"} <= set(prim["attributes"]), "viridis and the map's texture"
    assert len(glb["images"]) == 1 and len(glb["meshes"]) == 1
    # One scene node for the map's cells, not one per cell or rectangle.
    assert not [n for n in s.client.scene._handle_from_node_name if n.startswith("/obstacles/")]


def test_a_ros_map_as_a_zip_and_as_its_yaml_then_its_image(tab, tmp_path: Path) -> None:
    _, s = tab
    (tmp_path / "room.yaml").write_text(ROS_YAML)
    (tmp_path / "room.pgm").write_bytes(ROOM_PGM)
    want = maps.load_map(tmp_path / "room.yaml")
    upload(s, "room.zip", _zip({"maps/room.yaml": ROS_YAML.encode(), "maps/room.pgm": ROOM_PGM}))
    assert s.error == "" and s.scenario.map is not None
    got = s.scenario.map.grid
    assert (got.resolution, got.origin) == (0.25, (-1.0, -1.0))
    np.testing.assert_array_equal(got.occupied, want.occupied)
    np.testing.assert_array_equal(got.unknown, want.unknown)
    assert got.unknown[0].all() and got.occupied[0].all(), "the unknown top row, blocked by default"
    zipped = s.scenario
    # The YAML alone waits for its image, the scene unchanged; the image completes it.
    upload(s, "room.yaml", ROS_YAML)
    assert s.scenario is zipped
    assert "room.yaml read: now load its image room.pgm" in s.scenario_panel.error_md.content
    upload(s, "room.pgm", ROOM_PGM)
    assert s.error == "" and s.scenario is not zipped and s.scenario.map is not None
    assert "from file room.yaml and room.pgm" in s.scenario_panel.name_md.content
    np.testing.assert_array_equal(s.scenario.map.grid.occupied, want.occupied)
    assert s.scenario.bounds == zipped.bounds


def test_a_bare_image_is_read_at_the_panels_resolution(tab) -> None:
    _, s = tab
    s.scenario_panel.maps.resolution.value = 0.5
    px = np.full((6, 10), 255, np.uint8)
    px[2, 3:7] = 0
    upload(s, "plan.png", _png(px))
    g = s.scenario.map.grid
    assert s.error == "" and (g.width, g.height, g.resolution, g.origin) == (10, 6, 0.5, (0.0, 0.0))
    assert int(g.occupied.sum()) == 4 and g.blocked_at(2.0, 1.75)
    assert s.scenario.bounds.xmax == 5.0 and s.scenario.bounds.ymax == 3.0


def test_an_uploaded_map_keeps_the_robot_radius_and_its_ends_fit_it(tab) -> None:
    _, s = tab
    s.edit(lambda sc: sc.with_planner(robot_radius=0.6))
    upload(s, "gap.map", GAP_MAP)
    sc = s.scenario
    assert sc.planner.robot_radius == 0.6 and s.scenario_panel.maps.radius.value == 0.6
    for p in (sc.start, sc.goal):
        assert maps.distance_to_blocked(sc.map.grid, *p) >= 0.6


BAD_UPLOADS = [
    ("truncated.map", GAP_MAP.rsplit("\n", 4)[0], "truncated.map: map: 7 rows, height says 10 (file truncated)"),
    ("header.map", GAP_MAP.replace("type octile", "type hexagonal"), "header.map: type must be octile"),
    ("wide.map", "type octile\nheight 2\nwidth 3000\nmap\n", "wide.map: map is 3000 × 2 cells, larger than 2048"),
    ("text.png", b"this is not an image", "text.png: not a PGM or PNG image"),
    ("nores.yaml", ROS_YAML.replace("resolution: 0.25\n", ""), "nores.yaml: resolution: missing"),
    ("zero.yaml", ROS_YAML.replace("0.25", "0"), "zero.yaml: resolution must be > 0, not 0"),
    ("noimage.zip", _zip({"room.yaml": ROS_YAML.encode()}), "room.yaml: image: no file 'room.pgm' beside the YAML"),
    ("broken.zip", b"PK\x03\x04 not really a zip", "broken.zip: not a zip archive"),
    ("empty.zip", _zip({"notes.txt": b"hello"}), "empty.zip: holds no map"),
    ("big.map", b"x" * (MAX_FILE_BYTES + 1), f"big.map: file is larger than {MAX_FILE_BYTES // 1000} kB"),
    ("huge.pgm", encode_pgm(np.zeros((8, 2100), np.uint8)), "huge.pgm: map is 2100 × 8 cells, larger than 2048"),
    ("plan.docx", b"PK", "plan.docx: not a map file"),
    ("solid.map", "type octile\nheight 2\nwidth 3\nmap\n@@@\n@@@\n", "solid.map: no free cell for a robot of radius 0"),
]


@pytest.mark.parametrize(("name", "body", "message"), BAD_UPLOADS, ids=[b[0] for b in BAD_UPLOADS])
def test_a_bad_map_upload_says_what_is_wrong_and_changes_nothing(tab, name: str, body: Any, message: str) -> None:
    _, s = tab
    before = s.scenario
    snapshot = s.latest
    if name.endswith(".docx"):
        s.load_file(UploadedFile(name, body))  # not a map's ending: read as a scenario, which it is not
        assert s.error.startswith("not loaded: plan.docx")
        assert s.scenario is before
        return
    upload(s, name, body)
    assert s.error.startswith("not loaded: ") and message in s.error, s.error
    assert "\n" not in s.error and "Traceback" not in s.error
    assert message in s.scenario_panel.error_md.content.replace("\\", "")
    assert s.scenario is before and s.latest is snapshot, "the scene unchanged: nothing new planned"
    upload(s, "gap.map", GAP_MAP)  # the tab still works
    assert s.error == "" and s.scenario.map is not None


def test_a_yaml_then_another_image_is_refused_and_the_image_again_is_read_bare() -> None:
    up = MapUploads()
    up.read("room.yaml", ROS_YAML.encode())
    with pytest.raises(maps.MapError, match=re.escape("room.yaml: image: it names 'room.pgm', not 'other.pgm'")):
        up.read("other.pgm", ROOM_PGM)
    bare = up.read("other.pgm", ROOM_PGM, resolution=2.0)
    assert isinstance(bare, OccupancyGrid) and bare.resolution == 2.0 and bare.origin == (0.0, 0.0)


def test_a_zip_member_bigger_than_its_cap_is_not_decompressed() -> None:
    body = _zip({"m.yaml": b"image: m.pgm\n" + b"#" * 70_000})  # compresses to a few hundred bytes
    assert len(body) < 2_000
    with pytest.raises(maps.MapError, match=re.escape("m.yaml: 70 kB in bomb.zip, more than a map's 64 kB")):
        MapUploads().read("bomb.zip", body)


# -- the ends, the radius, the presets -------------------------------------------------------------------
def test_an_end_dropped_in_a_wall_is_refused_and_its_gizmo_goes_back(tab) -> None:
    _, s = tab
    upload(s, "gap.map", GAP_MAP)
    before = s.scenario
    assert not s.edit(lambda sc: edits.move_endpoint(sc, "start", *WALL), ("move", "start"))
    assert "start (10, 8.5) is in an occupied cell of gap.map (column 10, row 1): it stays at" in s.error
    assert s.scenario is before
    gizmo = s.obstacles_panel.gizmos["start"]
    gizmo.position = (WALL[0], WALL[1], 0.0)  # where the browser dropped it
    s._on_drag_end()
    np.testing.assert_allclose(gizmo.position[:2], before.start)
    # Free anywhere else, through the gap too: moved.
    assert s.edit(lambda sc: edits.move_endpoint(sc, "start", 10.0, 5.0), ("move", "start"))
    assert s.scenario.start == (10.0, 5.0) and s.error == ""
    # Nearer to the wall than the robot's radius: refused as the command line refuses it.
    s.edit(lambda sc: sc.with_planner(robot_radius=1.5))
    assert not s.edit(lambda sc: edits.move_endpoint(sc, "goal", 12.0, 8.0))
    assert "goal (12, 8) is 1 from a blocked cell of gap.map, nearer than the robot radius 1.5" in s.error


def test_the_radius_slider_sets_the_robot_radius_and_redraws_the_landscape(tab) -> None:
    c, s = tab
    upload(s, "gap.map", GAP_MAP)
    assert wait_for(lambda: planned(s))
    handle = s.scenario_panel.maps.radius
    assert (handle.min, handle.max, handle.step) == radius_limits(20.0) == (0.0, 1.0, 0.02)
    first = surface_glb(s)["bytes"], s.client.scene._handle_from_node_name["/surface"]
    c.send({"type": "GuiUpdateMessage", "uuid": handle._impl.uuid, "updates": {"value": 0.4}})
    assert wait_for(lambda: s.scenario.planner.robot_radius == 0.4)
    assert wait_for(lambda: planned(s) and s.latest.field.radius == 0.4)
    assert wait_for(lambda: s.client.scene._handle_from_node_name["/surface"] is not first[1]), "a new landscape"
    assert s.latest.min_clearance > 0 or s.latest.stop_reason == "no_path"
    assert s.undo() and s.scenario.planner.robot_radius == 0.0
    assert wait_for(lambda: handle.value == 0.0), "the slider follows undo"


def test_the_unknown_cells_box_frees_the_maps_unknown_cells(tab) -> None:
    c, s = tab
    upload(s, "room.zip", _zip({"room.yaml": ROS_YAML.encode(), "room.pgm": ROOM_PGM}))
    box = s.scenario_panel.maps.unknown_free
    assert not box.disabled and s.scenario.map.grid.occupied[0].all()
    c.send({"type": "GuiUpdateMessage", "uuid": box._impl.uuid, "updates": {"value": True}})
    assert wait_for(lambda: s.scenario.map.unknown == "free")
    g = s.scenario.map.grid
    assert not g.occupied[0].any() and g.unknown[0].all()
    assert "unknown cells free" in s.scenario_panel.maps.info_md.content
    s.load_preset("paper-static")
    assert box.disabled, "no map, nothing to free"


def test_the_shipped_maps_are_in_the_preset_menu(tab) -> None:
    _, s = tab
    assert {"office", "warehouse"} <= set(s.scenario_panel.preset_dropdown.options)
    assert all_presets()[-2:] == ["office", "warehouse"]
    for name in ("office", "warehouse"):
        s.load_preset(name)
        assert s.scenario.map is not None and s.scenario.name == name and s.error == ""
        assert s.scenario_panel.preset_dropdown.value == name
        assert f"**{name}** (preset)" in s.scenario_panel.name_md.content
        assert wait_for(lambda: planned(s), timeout=60)
        assert "TEXCOORD_0" in surface_glb(s)["meshes"][0]["primitives"][0]["attributes"]


# -- drawing a large map -----------------------------------------------------------------------------------
def test_a_2048_map_is_drawn_on_a_decimated_texture_its_walls_kept() -> None:
    occ = np.zeros((2048, 2048), dtype=bool)
    occ[:, 1001] = True  # one cell thick, at an odd column: it falls inside one texture pixel's block
    occ[5, :] = True
    grid = OccupancyGrid(occ, 0.05, (0.0, 0.0), "big")
    assert mapdraw.decimation(grid) == 2
    grey = mapdraw.occupancy_grey(grid)
    assert grey.shape == (1026, 1026)
    assert (grey[1:-1, 1 + 500] == mapdraw.OCCUPIED_GREY).all() and (grey[1 + 2, 1:-1] == mapdraw.OCCUPIED_GREY).all()
    assert (grey[0] == 255).all() and (grey[:, -1] == 255).all(), "the white border"
    assert (grey == mapdraw.OCCUPIED_GREY).sum() == 2 * 1024 - 1


def test_the_texture_lies_on_the_cells_of_the_world_frame() -> None:
    occ = np.zeros((4, 6), dtype=bool)
    occ[0, 5] = True  # the top-right cell
    unknown = np.zeros_like(occ)
    unknown[3, 0] = True  # the bottom-left, unknown and blocked
    grid = OccupancyGrid(occ | unknown, 0.5, (1.0, 2.0), "frame", unknown=unknown)
    grey = mapdraw.occupancy_grey(grid)
    assert grey[1, 6] == mapdraw.OCCUPIED_GREY and grey[4, 1] == mapdraw.UNKNOWN_GREY
    image, _ = mapdraw.texture(grid)
    pw, ph = image.size
    x0, y0, x1, y1 = grid.extent
    uv = mapdraw.texture_uv(grid, np.array([[x0, y0], [x1, y1], [x1 - 0.25, y1 - 0.25], [x0 - 5, y1 + 5]]))
    np.testing.assert_allclose(uv[0], [1 / pw, 1 / ph])  # the map's corners at the border's inner edge
    np.testing.assert_allclose(uv[1], [1 - 1 / pw, 1 - 1 / ph])
    col, row_from_bottom = uv[2] * (pw, ph)  # the top-right cell's centre: the occupied pixel
    assert grey[ph - 1 - int(row_from_bottom), int(col)] == mapdraw.OCCUPIED_GREY
    np.testing.assert_allclose(uv[3], [0.5 / pw, 1 - 0.5 / ph])  # off the map: the white border


# -- each tab's own grids ------------------------------------------------------------------------------------
def test_a_tabs_uploaded_map_outlives_everyone_elses_and_goes_with_the_tab(app) -> None:
    c = WireClient(app.port)
    assert wait_for(lambda: len(app.sessions) == 1)
    s = next(iter(app.sessions.values()))
    upload(s, "gap.map", GAP_MAP)
    grid = weakref.ref(s.scenario.map.grid)
    name = s.scenario.map.file
    assert name.startswith("grid:") and name in s.maps
    for i in range(20):  # others' grids, many more than the process keeps without an owner
        MapSpec.of_grid(OccupancyGrid(np.zeros((4, 4), bool), source=f"other-{i}"))
        MapHolder().spec(OccupancyGrid(np.zeros((4, 4), bool), source=f"tab-{i}"))
    assert s.edit(lambda sc: edits.move_endpoint(sc, "start", 2.5, 2.5)), s.error  # validated again, by name
    assert s.scenario.map.file == name
    # A scenario sent as text may not name a map held in memory (another tab's, or this one's).
    text = json.dumps(s.scenario.model_dump(mode="json"))
    with pytest.raises(ScenarioError, match="cannot name a map held in memory"):
        parse_scenario_text(text)
    s.load_file(UploadedFile("copy.json", text.encode()))
    assert "cannot name a map held in memory" in s.error
    c.close()
    assert wait_for(lambda: len(app.sessions) == 0)
    assert wait_for(lambda: len(s.maps) == 0), "the tab lets its grids go when it closes"
    assert grid() is not None  # while its scenarios still refer to it


def test_a_holders_grid_lives_while_held_or_referred_to_and_no_longer() -> None:
    holder = MapHolder(keep=2)
    grids = [OccupancyGrid(np.zeros((4, 4), bool), source=f"g{i}") for i in range(3)]
    specs = [holder.spec(g) for g in grids]
    refs = [weakref.ref(g) for g in grids]
    assert specs[0].file not in holder and specs[2].file in holder, "the two most recent held"
    sc = parse_scenario_text(
        json.dumps({"map": {"file": specs[1].file}, "start": [0.5, 0.5], "goal": [3.5, 3.5]}),
        base_dir=".",  # a file a program read: a held name resolves
    )
    assert sc.map is not None and sc.map.grid is grids[1]
    with pytest.raises(ScenarioError, match="cannot name a map held in memory"):
        parse_scenario_text(json.dumps({"map": {"file": specs[1].file}, "start": [0.5, 0.5], "goal": [3.5, 3.5]}))
    del grids, specs
    holder.close()
    gc.collect()
    assert [r() is None for r in refs] == [True, False, True], "only the one a scenario refers to stays"
    del sc
    gc.collect()
    assert refs[1]() is None
