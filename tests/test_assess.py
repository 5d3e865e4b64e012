"""`protean-mav assess` as a user runs it: local pool, a real Dask cluster, bad input."""

from __future__ import annotations

import json
import socket

import pytest
from cli_helpers import MISSIONS, paper_key, plan_json, run_cli, run_cli_here, snapshot

CAMPUS = MISSIONS / "campus_patrol.geojson"
OCT = MISSIONS / "case1_octagon.geojson"
QUICK = ("--planned-only", "--method", "awg", "--method", "none", "--shots", "600",
         "--seed", "5", "--flight-time", "1", "--json", "-q")
# The learned predictor on a small training set (one training key, 300 shots per path).
LEARN = ("--train-keys", "1", "--train-shots", "300")


def _assess(*args):
    proc = run_cli("assess", *args, timeout=180)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_assess_json_plot_and_the_attack(tmp_path):
    png = tmp_path / "hits.png"
    out = _assess(CAMPUS, *QUICK, "--plot", png, "--workers", "2")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    paths = {(r["path"], r["track"]) for r in out["rows"]}
    assert paths == {("reference", "planned"), ("awg-catmap", "planned"),
                     ("awg-keyed", "planned"), ("random-walk", "planned")}
    nw = out["next_waypoint"]
    assert nw["catmap"]["rate"] >= 0.8
    assert nw["keyed"]["ci99"][0] <= nw["keyed"]["uniform_rate"] <= nw["keyed"]["ci99"][1]
    # the same seed on one process gives the same numbers as on the pool of two
    assert _assess(CAMPUS, *QUICK, "--workers", "1")["rows"] == out["rows"]


def test_assess_a_plan_folder_uses_its_key_and_never_prints_it(tmp_path):
    plan_json(CAMPUS, tmp_path / "o")  # a keyed key (the default)
    key = json.loads((tmp_path / "o/patrol.key").read_text())
    proc = run_cli("assess", tmp_path / "o", *QUICK, timeout=180)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["key_source"] == "keyed"
    assert key["secret"]["keyed"] not in proc.stdout + proc.stderr


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("args, msg", [
    (("--shots", "0"), "--shots must be positive"),
    (("--shots", "-3"), "--shots must be positive"),
    (("--scheduler", "nonsense"), "not like tcp://HOST:PORT"),
    (("--radius", "0"), "radius"),
    (("--keyed-timing", "0.5"), "SPREAD,GROUP"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, args, msg):
    before = snapshot(tmp_path)
    proc = run_cli_here("assess", CAMPUS, *args, "--plot", tmp_path / "x.png", "-q")
    assert proc.returncode != 0 and msg in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert snapshot(tmp_path) == before


def test_unreachable_scheduler_and_key_of_another_mission(tmp_path):
    proc = run_cli("assess", CAMPUS, "--scheduler", f"tcp://127.0.0.1:{_free_port()}",
                   "--plot", tmp_path / "x.png", "-q")
    assert proc.returncode != 0 and "cannot reach the Dask scheduler" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / "x.png").exists()
    key = paper_key(tmp_path)
    plan_json(OCT, tmp_path / "oct", "--key", key)  # binds the key to the octagon
    proc = run_cli_here("assess", CAMPUS, "--key", key, "--plot", tmp_path / "x.png", "-q")
    assert proc.returncode != 0 and "belongs to another mission" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / "x.png").exists()


def test_a_local_dask_cluster_gives_the_same_numbers_as_the_local_pool():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  protocol="tcp://", host="127.0.0.1", scheduler_port=0,
                                  dashboard_address=None) as cluster:
        proc = run_cli("assess", CAMPUS, *QUICK[:-1], *LEARN, "--scheduler",
                       cluster.scheduler_address, timeout=180)
        assert proc.returncode == 0, proc.stderr
        assert f"on Dask cluster at {cluster.scheduler_address} (2 worker(s))" in proc.stderr
        on_dask = json.loads(proc.stdout)
    # one local process: the pool of two gives the same rows (the first test), and each of
    # its workers would import scikit-learn again (34 s against 14 s here, load 3-4)
    local = _assess(CAMPUS, *QUICK, *LEARN, "--workers", "1")
    assert local["learned"]["train_keys"] == 1  # issue 21: the learned predictor, the same
    assert "learned" in {r["predictor"] for r in on_dask["rows"]}  # numbers on Dask
    assert on_dask["rows"] == local["rows"]
    assert on_dask["next_waypoint"] == local["next_waypoint"]
