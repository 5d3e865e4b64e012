"""What ``plan`` writes and prints: the mission files (mission.plan, mission.waypoints,
path.geojson: deterministic bytes, written all or none) and the ``--json`` summary.
"""

from __future__ import annotations

from pathlib import Path

from ..fileio import write_many_atomic
from ..formats.geojson_out import path_geojson
from ..formats.qgc_plan import plan_json
from ..formats.wpl import waypoints_text
from .key import MissionKey
from .metrics import plan_metrics
from .planned import PlannedMission, mission_items

OUTPUT_FILES = ("mission.plan", "mission.waypoints", "path.geojson")


def render_outputs(planned: PlannedMission) -> dict[str, str]:
    """The mission files' contents, by file name (deterministic bytes)."""

    items, fence = mission_items(planned)
    home = (*planned.home_lonlat, 0.0)
    p = planned.geo.params
    return {
        "mission.plan": plan_json(items, fence, home, p.vehicle),
        "mission.waypoints": waypoints_text(items, home),
        "path.geojson": path_geojson(planned),
    }


def write_outputs(planned: PlannedMission, outdir: str | Path) -> list[Path]:
    """Write every mission file into ``outdir`` atomically (all or none)."""

    out = Path(outdir)
    files = {out / name: text for name, text in render_outputs(planned).items()}
    return write_many_atomic(files, secret=True)  # the future path: mode 0600


def summary(planned: PlannedMission, key: MissionKey) -> dict:
    """What `plan --json` prints: counts, lengths, speeds, alpha, metrics. No secret."""

    plan = planned.plan
    m = plan_metrics(plan)
    return {
        "mission": planned.geo.name,
        "key_fingerprint": key.fingerprint(),
        "vehicle": planned.geo.params.vehicle,
        "waypoints": int(len(plan.path)),
        "additional_waypoints": int(plan.is_awg.sum()),
        "laps": plan.laps,
        "reference_length_m": round(plan.reference_length_m, 3),
        "altered_length_m": round(plan.length_m, 3),
        "v_mps": round(plan.v_mps, 6),
        "required_speed_mps": round(plan.speed_mps, 6),
        "max_speed_mps": planned.geo.params.max_speed_mps,
        "tmax_s": plan.tmax_s,
        "duration_s": round(plan.duration_s, 3),
        "timing": "constant-speed" if planned.track is None else "kinematic",
        "speed_reserve_pct": planned.geo.params.speed_reserve_pct,
        "max_accel_mps2": planned.geo.params.max_accel_mps2,
        "max_yaw_rate_dps": planned.geo.params.max_yaw_rate_dps,
        "acceptance_radius_m": planned.geo.params.acceptance_radius_m,
        "flown_duration_s": (round(planned.track.duration_s, 3) if planned.track is not None
                             else None),
        "source": plan.source,
        "alpha_m": plan.alpha_m,
        "alpha_selected": planned.alpha_selected,
        "alpha_max_m": None if planned.alpha_max_m is None else round(planned.alpha_max_m, 3),
        "tau_s": plan.tau_s,
        "M_i": [int(v) for v in plan.M_i],
        "dropped_for_obstacles": plan.dropped_obstacle,
        "dropped_for_boundary": plan.dropped_boundary,
        "metrics": {k: (round(v, 6) if isinstance(v, float) else v) for k, v in m.as_dict().items()},
    }
