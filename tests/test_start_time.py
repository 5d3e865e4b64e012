"""The one ISO-8601 parser and the one start.json reader."""

from __future__ import annotations

import json
from datetime import UTC, datetime

import pytest

from protean_mav.errors import MissionInputError
from protean_mav.mission.start_time import START_FILE_FORMAT, parse_utc, read_start_file
from protean_mav.planning.key import parse_start


def test_parse_utc_reads_z_and_offsets_as_the_same_instant():
    a = parse_utc("2026-12-13T10:00:00Z")
    b = parse_utc("2026-12-13T11:00:00+01:00")
    assert a == b == datetime(2026, 12, 13, 10, tzinfo=UTC) and b.tzinfo is UTC
    assert parse_start("2026-12-13T10:00:00.5Z").microsecond == 500_000  # the key's name for it


@pytest.mark.parametrize("text, words", [("2026-12-13T10:00:00", "no time zone"),
                                         ("yesterday", "not an ISO-8601 time"), (None, "ISO")])
def test_parse_utc_refuses_in_one_sentence(text, words):
    with pytest.raises(MissionInputError, match=words) as exc:
        parse_utc(text, source="--start")
    assert str(exc.value).startswith("--start:") and "\n" not in str(exc.value)


def test_read_start_file_from_the_file_or_its_folder(tmp_path):
    (tmp_path / "start.json").write_text(json.dumps(
        {"format": START_FILE_FORMAT, "version": 1, "start_utc": "2026-12-13T10:00:00.250Z"}))
    for p in (tmp_path, tmp_path / "start.json"):
        text, when = read_start_file(p)
        assert text == "2026-12-13T10:00:00.250Z" and when.microsecond == 250_000


@pytest.mark.parametrize("content, words", [
    (None, "no such start file"), ("{oops", "not a readable start file"),
    ('{"start_utc": "2026-12-13T10:00:00Z"}', "not a protean-mav start file"),
    (json.dumps({"format": START_FILE_FORMAT, "start_utc": "10 o'clock"}), "not an ISO-8601"),
])
def test_bad_start_files(tmp_path, content, words):
    p = tmp_path / "start.json"
    if content is not None:
        p.write_text(content)
    with pytest.raises(MissionInputError, match=words):
        read_start_file(p)
