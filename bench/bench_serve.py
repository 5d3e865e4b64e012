"""The live command post under load: 10 vehicles at 10 Hz telemetry, 5 sessions.

1. Ten missions are planned (campus patrol, ten keys), each with a start.json naming its
   system id (1..10) and a start time of now.
2. An emitter process speaks MAVLink 2 as ten ArduPilot rovers on one UDP link (a router's
   view): HEARTBEAT and MISSION_CURRENT at 1 Hz, GLOBAL_POSITION_INT at ``--hz`` for each,
   at each key's predicted position.
3. The server: serve's own objects (``Fleet``, ``FleetReader``, ``CommandPost``, what
   ``protean-mav serve --connect udpin:... --key 1=...`` builds) in this process, with a
   stamp after each push (the WebSocket frame has been written).
4. ``--sessions`` pages in one headless Debian chromium (playwright), each its own Bokeh
   session: for every vehicle row whose receive stamp (``rx_unix``, taken by serve when
   the telemetry message was parsed) is new to that page, browser latency = the page's
   clock when BokehJS applied it - rx_unix: an upper bound of the server's
   (received -> sent), which is stamped in the server. (Bokeh's Python client is not used:
   its read loop recurses once per message and fails after about a thousand.)
   Fixes superseded before a push went out (pushes are coalesced) are not counted as sent.
5. The server's CPU share = this process's CPU time over the window / the window.

Usage: ``python -m bench.bench_serve [--vehicles 10] [--hz 10] [--sessions 5,1]
[--nice 19,0,pin] [--seconds 30] [--repeat 2] [--write]``; ``--write`` replaces this section of
BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from bench import write_section

os.environ["MAVLINK20"] = "1"
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

BEGIN = "<!-- section: serve (bench/bench_serve.py, protean_mav/web/) -->"
END = "<!-- end section: serve -->"


# -- the emitter: ten vehicles on one link --------------------------------------------------

def emit(port: int, keys: list[str], hz: float, seconds: float) -> None:
    from protean_mav.mavlink.link import mavutil
    from protean_mav.mission.items import deg_to_e7
    from protean_mav.planning.replay import Replay

    replays = [Replay.from_key_file(k, json.loads((Path(k).parent / "start.json")
                                                  .read_text())["start_utc"]) for k in keys]
    conn = mavutil().mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1)
    mav = conn.mav
    t0 = time.monotonic()
    next_hb = 0.0
    k = 0
    period = 1.0 / hz
    while time.monotonic() - t0 < seconds:
        now = time.monotonic()
        hb = now >= next_hb
        if hb:
            next_hb = now + 1.0
        for i, r in enumerate(replays):
            mav.srcSystem, mav.srcComponent = i + 1, 1
            if hb:
                mav.heartbeat_send(10, 3, 1 | 128, 4, 4)  # ArduPilot rover, AUTO (4)
                mav.mission_current_send(1 + k // 10, 0)
            t_s = r.seconds_since_start(datetime.now(UTC))
            lat, lon, _ = r.position_at(t_s)
            boot_ms = int((now - t0) * 1000)
            mav.global_position_int_send(boot_ms, deg_to_e7(lat), deg_to_e7(lon), 488_000, 0,
                                         0, 0, 0, 65535)
        k += 1
        time.sleep(max(0.0, t0 + k * period - time.monotonic()))


# -- the browser sessions ----------------------------------------------------------------

LISTEN_JS = """() => {
  // In the page: every change of the vehicles source that BokehJS applies from the
  // WebSocket; a row whose receive stamp is new is one fix delivered to this browser.
  const src = Bokeh.documents[0].get_model_by_name('vehicles');
  window.__lat = []; window.__at = []; const seen = {};
  src.properties.data.change.connect(() => {
    const now = Date.now() / 1000, d = src.data;
    for (let i = 0; i < d.sysid.length; i++) {
      const rx = d.rx_unix[i];
      if (Number.isFinite(rx) && seen[d.sysid[i]] !== rx) {
        seen[d.sysid[i]] = rx; window.__lat.push((now - rx) * 1000); window.__at.push(now);
      }
    }
  });
}"""


def _descendants(pid: int) -> list[int]:
    """Every live process below ``pid`` (read from /proc: the bench needs nothing more)."""
    parent: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # gone meanwhile
        parent[int(stat.parent.name)] = int(fields[1])
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out += kids
        todo += kids
    return out


def lower_autogroups(nice: int) -> list[str]:
    """Give every scheduling autogroup below this process the niceness ``nice``.

    chromium calls setsid() at start, so it and all its renderers form their own autogroup
    (``/proc/sys/kernel/sched_autogroup_enabled`` is 1 here), and the kernel shares the
    CPU between autogroups first: plain ``nice`` on the launching process is then
    meaningless to the server, and chromium even raises its browser and GPU processes to
    nice -8 inside its group. A group's own niceness (sched(7), "The autogroup feature")
    is what lowers the browsers below the server. Returns the groups changed."""
    mine = Path("/proc/self/autogroup").read_text().split()[0]
    done: list[str] = []
    for pid in _descendants(os.getpid()):
        try:
            f = Path(f"/proc/{pid}/autogroup")
            group = f.read_text().split()[0]
            if group != mine and group not in done:
                f.write_text(str(nice))
                done.append(group)
        except OSError:
            continue
    return done


def browsers(url: str, n: int, seconds: float, out_path: str,
             viewport: str = "1200x900", nice: int = 19, cpu: int | None = None) -> None:
    """``n`` pages (n Bokeh sessions) in Debian's chromium, network limited to loopback;
    with ``cpu``, chromium and playwright run on that CPU only (chromium keeps the
    affinity it inherits)."""
    from playwright.sync_api import sync_playwright
    from web_helpers import CHROMIUM, CHROMIUM_ARGS

    if cpu is not None:
        os.sched_setaffinity(0, {cpu})

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        if Path("/proc/self/autogroup").exists():
            groups = lower_autogroups(nice)
            print(f"browsers: autogroup niceness {nice} for {len(groups)} group(s)",
                  file=sys.stderr, flush=True)
        pages = []
        for _ in range(n):
            w, h = (int(v) for v in viewport.split("x"))
            page = browser.new_page(viewport={"width": w, "height": h})
            page.goto(url)
            page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                                   "Bokeh.documents[0].get_model_by_name('vehicles')")
            page.evaluate(LISTEN_JS)
            pages.append(page)
        time.sleep(seconds)
        res = [page.evaluate("() => ({lat_ms: window.__lat, at_s: window.__at})")
               for page in pages]
        browser.close()
    Path(out_path).write_text(json.dumps(res))


# -- the run ---------------------------------------------------------------------------------

class _Instrumented:
    """CommandPost with a stamp after each push: by then Bokeh has serialised the change
    and handed the WebSocket frame to Tornado, whose write goes to the socket at once."""

    @staticmethod
    def make(post_cls):
        class Post(post_cls):
            def __init__(self, *a, **k):
                super().__init__(*a, **k)
                self.sent_ms: list[float] = []
                self.split_ms: list[tuple[float, float]] = []
                self._seen: dict = {}
                self.measure = False

            def _flush(self):
                self._tf = time.time()
                super()._flush()

            def _push(self, doc, cols):
                t_in = time.time()
                super()._push(doc, cols)
                now = time.time()
                if self.measure:  # (flush -> push starts, push itself)
                    self.split_ms.append(((t_in - self._tf) * 1000, (now - t_in) * 1000))
                seen = self._seen.setdefault(id(doc), {})
                for s, rx in zip(cols["sysid"], cols["rx_unix"]):
                    if rx == rx and seen.get(s) != rx:
                        seen[s] = rx
                        if self.measure:
                            self.sent_ms.append((now - rx) * 1000.0)

        return Post


def run(n_vehicles: int, hz: float, n_sessions: int, seconds: float, work: Path,
        browser_nice: int = 19, min_push_s: float = 0.02, viewport: str = "1200x900",
        pin: bool = False) -> dict:
    """serve's library objects in this process (what ``protean-mav serve`` runs: Fleet,
    FleetReader, CommandPost); emitter and clients in their own processes."""
    import numpy as np
    from tornado.ioloop import IOLoop
    from upload_helpers import free_udp_port, run_cli

    from protean_mav.fileio import write_atomic
    from protean_mav.mavlink.link import open_link
    from protean_mav.web.fleet import Fleet, FleetReader
    from protean_mav.web.server import CommandPost
    from protean_mav.web.sources import load_mission

    keys = []
    start = datetime.now(UTC).isoformat().replace("+00:00", "Z")
    for i in range(n_vehicles):
        out = work / f"v{i + 1}"
        if not (out / "patrol.key").is_file():
            p = run_cli("plan", str(ROOT / "missions" / "campus_patrol.geojson"), "-o", str(out))
            if p.returncode:
                raise SystemExit(p.stderr)
        write_atomic(out / "start.json", json.dumps({
            "format": "protean-mav start", "version": 1, "start_utc": start,
            "vehicle": {"system_id": i + 1}}))
        keys.append(str(out / "patrol.key"))
    missions = {i + 1: load_mission(k) for i, k in enumerate(keys)}
    # pin: the browsers on the last CPU, the server (and the emitter it starts) on the
    # others: the closest a one-machine bench comes to browsers on their own machines
    all_cpus = os.sched_getaffinity(0)
    browser_cpu = max(all_cpus) if pin else None
    if pin:
        os.sched_setaffinity(0, all_cpus - {browser_cpu})
    port = free_udp_port()
    fleet = Fleet(missions)
    post = _Instrumented.make(CommandPost)(fleet, port=0, min_push_s=min_push_s)
    loop = IOLoop.current()
    post.start()
    reader = FleetReader(fleet, [open_link(f"udpin:127.0.0.1:{port}")], telemetry_hz=hz)
    reader.start()
    warm_s = 5.0
    me = [sys.executable, "-m", "bench.bench_serve"]
    back = ["nice", "-n", str(-os.nice(0))] if os.nice(0) else []  # emitter at 0 again
    em = subprocess.Popen([*back, *me, "--emit", str(port), "--hz", str(hz), "--seconds",
                           str(warm_s + seconds + 60.0), *keys], cwd=ROOT)
    out = work / "browsers.json"
    clients: list = []
    marks: dict = {}

    # Operators' browsers run on their own machines; here they share the two cores with
    # the server, so they run at the lowest priority (--nice 0 to give them equal share):
    # this ``nice`` covers playwright's driver, lower_autogroups chromium.
    nice = ["nice", "-n", str(browser_nice - os.nice(0))] if browser_nice else []

    def start_clients():
        clients.append(subprocess.Popen([*nice, *me, "--client", post.url, "--sessions",
                                         str(n_sessions), "--seconds", str(seconds + 5.0),
                                         "--out", str(out), "--viewport", viewport,
                                         "--nice", str(browser_nice),
                                         *(["--cpu", str(browser_cpu)] if pin else [])],
                                        cwd=ROOT))

    def wait_sessions():
        if len(post._docs) < n_sessions:
            loop.call_later(0.2, wait_sessions)
            return
        loop.call_later(3.0, begin)  # past the sessions' first reads

    def begin():
        loop.call_later(seconds, end)
        post.measure = True
        marks["c0"], marks["w0"] = time.process_time(), time.monotonic()
        marks["load"] = os.getloadavg()[0]
        marks["docs"] = len(post._docs)

    def end():
        post.measure = False
        marks["c1"], marks["w1"] = time.process_time(), time.monotonic()
        finish()

    def finish():  # the loop serves the clients until they have closed their sessions
        if any(c.poll() is None for c in clients):
            loop.call_later(0.2, finish)
        else:
            loop.stop()

    loop.call_later(warm_s, start_clients)  # vehicles heard and streaming first
    loop.call_later(warm_s + 0.5, wait_sessions)
    loop.start()
    for c in clients:
        c.wait(timeout=60)
    em.terminate()
    em.wait(timeout=15)
    reader.stop()
    post.stop()
    os.sched_setaffinity(0, all_cpus)
    a = np.array(post.sent_ms)
    split = np.array(post.split_ms)
    docs = json.loads(out.read_text())
    # the browsers' view, from 3 s after each page started listening
    cl = np.array([x for d in docs for x, t in zip(d["lat_ms"], d["at_s"])
                   if t - d["at_s"][0] >= 3.0])
    window = marks["w1"] - marks["w0"]
    expected = n_vehicles * hz * window * marks["docs"]
    return {"vehicles": n_vehicles, "hz": hz, "sessions": marks["docs"], "seconds": window,
            "sent": len(a), "sent_share": len(a) / expected,
            "p50_ms": float(np.percentile(a, 50)), "p95_ms": float(np.percentile(a, 95)),
            "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max()),
            "browser_p50_ms": float(np.percentile(cl, 50)),
            "browser_p95_ms": float(np.percentile(cl, 95)),
            "cpu_share": (marks["c1"] - marks["c0"]) / window, "load": marks["load"],
            "nice": browser_nice, "pinned": pin, "min_push_ms": min_push_s * 1000.0,
            "server_nice": os.nice(0),
            "queue_p95_ms": float(np.percentile(split[:, 0], 95)),
            "push_p50_ms": float(np.percentile(split[:, 1], 50)),
            "push_max_ms": float(split[:, 1].max())}


def section(results: list[dict]) -> str:
    cpu = platform.processor() or platform.machine()
    lines = [BEGIN, "",
             f"### Live command post: telemetry to WebSocket ({datetime.now(UTC):%Y-%m-%d})",
             "",
             f"Machine: {platform.machine()} ({cpu}), {os.cpu_count()} cores, Python "
             f"{platform.python_version()}, Bokeh 3.9, Debian chromium, "
             "`python -m bench.bench_serve --sessions 5,1 --nice 19,0,pin --repeat 2` (30 s "
             "per run). Ten "
             "vehicles are one emitter process speaking MAVLink 2 over one UDP link (HEARTBEAT "
             "and MISSION_CURRENT at 1 Hz, GLOBAL_POSITION_INT at 10 Hz each, at each key's "
             "predicted position); the server is serve's own objects (Fleet, FleetReader, "
             "CommandPost) in the bench process; the sessions are pages in one headless "
             "chromium (playwright). Operators' browsers run on their own machines; here they "
             "share the two cores with the server, so the browsers' scheduling group is given "
             "the niceness in the **browsers** column (19: the server first; 0: an equal "
             "share with the server; own CPU: nice 0, but the browsers on CPU 1 and the "
             "server and emitter on CPU 0, the closest this machine comes to browsers on "
             "machines of their own). It is "
             "the group's niceness (`/proc/PID/autogroup`) because chromium calls setsid() "
             "and so forms an autogroup of its own, which plain `nice` does not reach. "
             "**sent**: from serve's receive stamp of a GLOBAL_POSITION_INT to the end of the "
             "push that put it on a session's WebSocket (Bokeh has serialised it and Tornado "
             "has written it), per session and fix; **of all**: such deliveries over vehicles "
             "× Hz × seconds × sessions (fixes superseded before a push are not sent; pushes "
             "at most every 20 ms). **browser**: the same stamp to the moment BokehJS in the "
             "page has applied the change (same clock). CPU: the server process's CPU seconds "
             "per wall second (100 % = one core). The load average is the machine's at the "
             "start of the window. **queue**: from a flush to the start of a session's push on "
             "the server's loop; **push**: the push itself (set the source's data, Bokeh "
             "serialises and writes).", "",
             "| vehicles × Hz | sessions | browsers | s | fixes sent | of all | sent p50 ms | "
             "sent p95 ms | sent p99 ms | sent max ms | browser p50 ms | browser p95 ms | "
             "server CPU | queue p95 ms | push p50 / max ms | load avg |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        lines.append(
            f"| {r['vehicles']} × {r['hz']:g} | {r['sessions']} | nice {r['nice']}"
            f"{', own CPU' if r.get('pinned') else ''} | "
            f"{r['seconds']:.0f} | "
            f"{r['sent']:,} | {100 * r['sent_share']:.0f} % | {r['p50_ms']:.1f} | "
            f"{r['p95_ms']:.1f} | {r['p99_ms']:.1f} | {r['max_ms']:.1f} | "
            f"{r['browser_p50_ms']:.1f} | {r['browser_p95_ms']:.1f} | "
            f"{100 * r['cpu_share']:.0f} % | {r['queue_p95_ms']:.1f} | "
            f"{r['push_p50_ms']:.1f} / {r['push_max_ms']:.1f} | {r['load']:.1f} |")
    lines += ["", "Target: p95 < 100 ms (sent).", "", END]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=10)
    ap.add_argument("--hz", type=float, default=10.0)
    ap.add_argument("--sessions", default="5",
                    help="browser sessions; a list such as 5,1 runs each in turn")
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--nice", default="19",
                    help="niceness of the browsers' scheduling group; a list such as 19,0 "
                         "runs each in turn; 'pin' is nice 0 with the browsers on a CPU of "
                         "their own (the last) and the server on the others")
    ap.add_argument("--cpu", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--viewport", default="1200x900", help="each page's size, WxH")
    ap.add_argument("--server-nice", type=int, default=0,
                    help="niceness of the server (negative: before others; needs root)")
    ap.add_argument("--min-push-ms", type=float, default=20.0,
                    help="serve's shortest interval between two pushes")
    ap.add_argument("--write", action="store_true", help="update BENCHMARKS.md")
    ap.add_argument("--emit", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--client", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    ap.add_argument("keys", nargs="*", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.emit:
        emit(a.emit, a.keys, a.hz, a.seconds)
        return 0
    if a.client:
        browsers(a.client, int(a.sessions), a.seconds, a.out, a.viewport, int(a.nice), a.cpu)
        return 0
    import tempfile

    if a.server_nice:
        os.nice(a.server_nice)
    with tempfile.TemporaryDirectory(prefix="bench_serve.", dir=os.environ.get("BENCH_TMP")) as tmp:
        results = []
        for nice in str(a.nice).split(","):
            for n in (int(x) for x in str(a.sessions).split(",")):
                for _ in range(a.repeat):
                    r = run(a.vehicles, a.hz, n, a.seconds, Path(tmp),
                            0 if nice == "pin" else int(nice), a.min_push_ms / 1000.0,
                            a.viewport, pin=nice == "pin")
                    print(json.dumps(r), flush=True)
                    results.append(r)
    text = section(results)
    print(text)
    if a.write:
        write_section(BEGIN, END, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
