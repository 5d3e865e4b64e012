"""protean-mav metrics: MAE, ANDC, MAA, RA of a planned mission (paper Sec. 5.1)."""

from __future__ import annotations

import json
from pathlib import Path

import click

from .key_access import key_access_options


@click.command(
    "metrics",
    epilog="""\b
Examples:
  protean-mav metrics out/campus/patrol.key
  protean-mav metrics out/oct/patrol.key --points-per-lap 120 --json

MAE (eq. 11) uses L = points-per-lap x laps corresponding points; MAA (eq. 12) is given
for line orientations (the reading that reproduces the paper) and for headings; RA is
the range of signed heading changes; ANDC counts direction changes per second.""",
)
@click.argument("key_path", type=click.Path(path_type=Path))
@click.option("--points-per-lap", default=120, show_default=True, type=click.IntRange(1),
              help="MAE sample points per lap (the paper: 120).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@key_access_options
def command(key_path: Path, points_per_lap: int, as_json: bool, unlock):
    """Unpredictability metrics of the mission a key describes."""
    from ..planning.key import load_key
    from ..planning.key_binding import planned_from_key
    from ..planning.metrics import plan_metrics

    if key_path.is_dir():
        key_path = key_path / "patrol.key"
    planned = planned_from_key(load_key(key_path, unlock))
    m = plan_metrics(planned.plan, points_per_lap).as_dict()
    m["v_mps"] = planned.plan.v_mps
    m["required_speed_mps"] = planned.plan.speed_mps
    if as_json:
        click.echo(json.dumps(m, indent=2, sort_keys=True))
        return
    click.echo(
        f"MAE  {m['mae_m']:.4f} m  (L = {m['L']})\n"
        f"MAA  {m['maa_rad']:.4f} rad (line orientations), {m['maa_heading_rad']:.4f} rad (headings)\n"
        f"RA   {m['ra']}  ({m['ra_rad'][0]:+.4f} .. {m['ra_rad'][1]:+.4f} rad)\n"
        f"ANDC {m['andc_per_s']:.4f} direction changes per second\n"
        f"v    {m['v_mps']:.4f} m/s (eq. 9), required {m['required_speed_mps']:.4f} m/s"
    )
