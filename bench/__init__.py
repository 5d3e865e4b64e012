"""Benchmarks (not timed tests): ``python -m bench`` runs every bench/bench_*.py."""


def write_section(begin: str, end: str, text: str) -> None:
    """Replace the BENCHMARKS.md section between the ``begin`` and ``end`` markers with
    ``text`` (which carries both markers), or append it; written atomically."""
    from pathlib import Path

    from protean_mav.fileio import write_atomic

    path = Path(__file__).resolve().parents[1] / "BENCHMARKS.md"
    doc = path.read_text() if path.exists() else "# Benchmarks\n"
    if begin in doc and end in doc:
        head, rest = doc.split(begin, 1)
        _, tail = rest.split(end, 1)
        doc = head + text + tail
    else:
        doc = doc.rstrip("\n") + "\n\n" + text + "\n"
    write_atomic(path, doc)


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), for the machine line of a result."""
    import platform
    from pathlib import Path

    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"
