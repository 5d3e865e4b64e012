"""`upload` is one transaction: the vehicle ends with its old mission and fence or with the
new ones, never a mix (issue 22, finding 3).

Each failure point of the upload on a scripted vehicle (the project's mission server
behind a socket, faults injected at its seams), holding an old mission and fence when the
upload starts: no space for the fence, no space for the mission after the fence went up,
the link dropping in the middle of the fence, a NAK of a fence item, a NAK of a mission
item on a vehicle that writes mission items as they arrive (as ArduPilot does), more fence
items than a 16-bit count. Then the same no-space case on protean-sitl, read back with
`protean-mav download`. What the vehicle holds afterwards is compared item by item with
what it held before.
"""

from __future__ import annotations

import math

import pytest
from upload_helpers import ScriptedVehicle, Sitl, run_cli, sample_items, stderr_lines

from protean_mav.formats.qgc_plan import plan_json, read_plan
from protean_mav.mavlink.mission_protocol.constants import (
    MAV_MISSION_INVALID,
    MAV_MISSION_INVALID_PARAM1,
)
from protean_mav.mission.item_builder import fence_items_e7
from protean_mav.mission.items import deg_to_e7, home_item, with_home_item
from protean_mav.mission.mavlink_enums import MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_MISSION

HOME = (8.5456, 47.3977, 408.0)
MISSION, FENCE = MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_FENCE
ARDUPILOT = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA: home is item 0


def polygon(n: int, radius_deg: float = 0.003, inclusion: bool = True):
    """A convex n-vertex fence polygon around HOME, as (inclusion, [(lat_e7, lon_e7)])."""
    verts = [(deg_to_e7(HOME[1] + radius_deg * math.sin(2 * math.pi * k / n)),
              deg_to_e7(HOME[0] + radius_deg * math.cos(2 * math.pi * k / n)))
             for k in range(n)]
    return inclusion, verts


def fence(*sizes: int):
    return fence_items_e7([polygon(n, 0.003 + 0.0005 * i, i == 0)
                           for i, n in enumerate(sizes)])


def keys(items) -> list:
    return [it.key() for it in items]


OLD_MISSION = sample_items(10, seed=11)
OLD_FENCE = fence(5)


def old_plans(ardupilot: bool = False) -> dict:
    mission = OLD_MISSION
    if ardupilot:
        mission = with_home_item(OLD_MISSION, home_item(HOME[:2], HOME[2]))
    return {MISSION: mission, FENCE: OLD_FENCE}


def new_plan(tmp_path, n_mission: int, fence_items) -> tuple:
    out = tmp_path / "new"
    out.mkdir()
    text = plan_json(sample_items(n_mission, seed=22), fence_items, HOME, "rover")
    (out / "mission.plan").write_text(text)
    return out, read_plan(text)


def upload(outdir, v, *extra, timeout_s: str = "20"):
    return run_cli("upload", str(outdir), "--connect", v.url, "--timeout", timeout_s,
                   "--via", "mission", "--no-signing-warning", *extra, timeout_s=90)


def fails_in_one_line(proc, *words) -> str:
    lines = stderr_lines(proc)
    assert proc.returncode == 3, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr and len(lines) == 1, proc.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def holds_old(v, ardupilot: bool = False) -> None:
    old = old_plans(ardupilot)
    start = 1 if ardupilot else 0  # ArduPilot's item 0 is its own home
    assert keys(v.stored[MISSION][start:]) == keys(old[MISSION][start:]), "mission changed"
    assert keys(v.stored[FENCE]) == keys(old[FENCE]), "fence changed"


def test_fence_refused_for_space_leaves_old_mission_and_fence(tmp_path):
    outdir, _ = new_plan(tmp_path, 20, fence(50))
    with ScriptedVehicle("no_space", capacity=40, plans=old_plans()) as v:
        proc = upload(outdir, v)
        holds_old(v)
    line = fails_in_one_line(proc, "fence upload failed", "no room for 50 items")
    assert "nothing was changed" in line


def test_mission_refused_for_space_after_the_fence_puts_the_fence_back(tmp_path):
    """On an ArduPilot-like vehicle the capacity probe itself truncates the mission: both
    plans are put back."""
    outdir, _ = new_plan(tmp_path, 30, fence(8))
    with ScriptedVehicle("no_space", capacity=25, autopilot=ARDUPILOT, ardupilot_mission=True,
                         plans=old_plans(ardupilot=True)) as v:
        proc = upload(outdir, v)
        holds_old(v, ardupilot=True)
    line = fails_in_one_line(proc, "mission upload failed", "no room for 31 items")
    assert "put back the vehicle's previous" in line and "fence" in line


def test_link_drop_in_the_middle_of_the_fence_leaves_old_mission_and_fence(tmp_path):
    outdir, _ = new_plan(tmp_path, 20, fence(8))
    with ScriptedVehicle("drop", drop_after=3, drop_type=FENCE, plans=old_plans()) as v:
        proc = upload(outdir, v, timeout_s="15")
        holds_old(v)
    line = fails_in_one_line(proc, "fence upload stopped at item 3 of 8")
    assert "the mission was not touched" in line


def test_fence_item_refused_leaves_old_mission_and_fence(tmp_path):
    outdir, _ = new_plan(tmp_path, 20, fence(8))
    with ScriptedVehicle(nak=(FENCE, 4, MAV_MISSION_INVALID_PARAM1), plans=old_plans()) as v:
        proc = upload(outdir, v)
        holds_old(v)
    line = fails_in_one_line(proc, "fence upload failed")
    assert "nothing was changed" in line


def test_mission_item_refused_on_ardupilot_like_vehicle_puts_both_back(tmp_path):
    """The vehicle stores mission items as they arrive, so the NAK at item 6 leaves it with
    the first new items over the old ones; the upload writes the old mission and fence
    back."""
    outdir, _ = new_plan(tmp_path, 20, fence(8))
    with ScriptedVehicle(autopilot=ARDUPILOT, ardupilot_mission=True,
                         nak=(MISSION, 6, MAV_MISSION_INVALID),
                         plans=old_plans(ardupilot=True)) as v:
        proc = upload(outdir, v)
        holds_old(v, ardupilot=True)
    line = fails_in_one_line(proc, "mission upload failed")
    assert "put back the vehicle's previous mission and fence" in line


def test_a_good_upload_replaces_both_and_an_empty_fence_clears(tmp_path):
    """The success side of the transaction: new mission and new fence; a .plan without a
    fence clears the vehicle's; a .waypoints file leaves the fence alone."""
    from protean_mav.formats.wpl import waypoints_text

    outdir, (items, new_fence, _) = new_plan(tmp_path, 20, fence(8, 4))
    with ScriptedVehicle(plans=old_plans()) as v:
        proc = upload(outdir, v, "--verify")
        assert proc.returncode == 0, proc.stderr
        assert keys(v.stored[MISSION]) == keys(items)
        assert keys(v.stored[FENCE]) == keys(new_fence)
        assert "backup: the vehicle holds 10 mission items and 5 fence items" in proc.stdout
        bare = tmp_path / "bare"
        bare.mkdir()
        (bare / "mission.plan").write_text(plan_json(sample_items(6), [], HOME, "rover"))
        proc = upload(bare, v)
        assert proc.returncode == 0, proc.stderr
        assert v.stored[FENCE] == [] and len(v.stored[MISSION]) == 6
        assert "fence: cleared the vehicle's 12 items" in proc.stdout
        v.server.replace(FENCE, list(OLD_FENCE))
        wpl = tmp_path / "route.waypoints"
        wpl.write_text(waypoints_text(sample_items(7), HOME))
        proc = upload(wpl, v)
        assert proc.returncode == 0, proc.stderr
        assert keys(v.stored[FENCE]) == keys(OLD_FENCE) and len(v.stored[MISSION]) == 7


def test_over_65535_fence_items_is_one_line_and_nothing_is_sent(tmp_path):
    out = tmp_path / "huge"
    out.mkdir()
    (out / "mission.plan").write_text(
        plan_json(sample_items(5), fence(70_000), HOME, "rover"))
    with ScriptedVehicle(plans=old_plans()) as v:
        proc = upload(out, v)
        holds_old(v)
        assert v.counts_seen == []  # not one MISSION_COUNT went out
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    lines = stderr_lines(proc)
    assert len(lines) == 1 and "65,535" in lines[0], lines


def test_the_16_bit_count_includes_home_only_on_a_vehicle_that_keeps_it():
    """65,535 mission items fit MAVLink's count on a vehicle that takes the items as they
    are (it is then the vehicle's room that refuses them); on ArduPilot home goes in as item
    0, 65,536 items, refused before one MISSION_COUNT is sent. In-process (run_upload over
    the pymavlink backend): a CLI run would spend seconds parsing an 11 MB .plan."""
    import time

    from protean_mav.errors import LinkError, MissionInputError
    from protean_mav.formats.mission_source import MissionSource
    from protean_mav.mavlink.upload import PymavlinkBackend, run_upload

    full = MissionSource("full.plan", ".", tuple(sample_items(1)) * 65_535, (), HOME)

    def upload_full(v):
        be = PymavlinkBackend(v.url, deadline=time.monotonic() + 20)
        try:
            run_upload(full, be)
        finally:
            be.close()

    with ScriptedVehicle("no_space", capacity=100, plans=old_plans()) as v:
        with pytest.raises(LinkError, match="no room for 65535 items"):
            upload_full(v)
        holds_old(v)
        assert 65_535 in v.counts_seen, v.counts_seen
    with ScriptedVehicle(autopilot=ARDUPILOT, plans=old_plans(ardupilot=True)) as v:
        with pytest.raises(MissionInputError, match="65,536 items.*nothing was sent"):
            upload_full(v)
        holds_old(v, ardupilot=True)
        assert v.counts_seen == []


@pytest.mark.slow
def test_protean_sitl_keeps_old_mission_and_fence_when_the_fence_has_no_room(tmp_path):
    old = tmp_path / "old"
    old.mkdir()
    (old / "mission.plan").write_text(plan_json(OLD_MISSION, OLD_FENCE, HOME, "rover"))
    new, _ = new_plan(tmp_path, 20, fence(50))

    def download(sitl, name):
        path = tmp_path / name
        got = run_cli("download", "--connect", sitl.url, "-o", str(path), "--timeout", "20")
        assert got.returncode == 0, got.stderr
        return read_plan(path.read_text())

    with Sitl("--capacity", "40") as sitl:
        assert upload(old, sitl, "--verify").returncode == 0
        before = download(sitl, "before.plan")
        proc = upload(new, sitl)
        after = download(sitl, "after.plan")
    fails_in_one_line(proc, "fence upload failed", "no room for 50 items")
    assert len(before[0]) == len(OLD_MISSION) and len(before[1]) == len(OLD_FENCE)
    assert keys(after[0]) == keys(before[0]) and keys(after[1]) == keys(before[1])
