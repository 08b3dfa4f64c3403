"""The soak's F1 and F9 replays (scripts/soak_heavy.py) send what issue 22 found: a valid upload inside every
cap that once took gigabytes, and scenes whose iterations once took seconds."""

from __future__ import annotations

import sys
from pathlib import Path

from fds_core.scenario import MAX_FILE_BYTES, parse_scenario_text

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))

from soak_heavy import circles_json, polygons_json


def test_f1s_upload_is_500_convex_64_gons_inside_the_file_cap() -> None:
    body = polygons_json()
    assert 500_000 < len(body) < MAX_FILE_BYTES  # issue 22 measured 582 kB
    sc = parse_scenario_text(body.decode(), source="polygons.json")
    assert len(sc.obstacles) == 500
    assert {len(ob.vertices) for ob in sc.obstacles} == {64}  # type: ignore[union-attr]


def test_f9s_scenes_ask_for_the_far_field_floor_and_a_budget() -> None:
    for body in (circles_json(support=None, time_budget=10.0), polygons_json(support=None, time_budget=10.0)):
        sc = parse_scenario_text(body.decode(), source="f9.json")
        assert len(sc.obstacles) == 500
        assert sc.planner.support is None and sc.planner.time_budget == 10.0


def test_the_replays_are_picked_by_name() -> None:
    from soak_findings import Findings

    f = Findings.__new__(Findings)  # no server: only the selection
    f.only = {"F1", "F9"}
    assert f.wanted("F1") and f.wanted("F9") and not f.wanted("F2") and not f.wanted("CLI")
    f.only = {"F8"}
    assert f.wanted("F6/F8")
    f.only = None
    assert f.wanted("F4")
