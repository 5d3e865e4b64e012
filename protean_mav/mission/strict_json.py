"""Strict JSON text: ``json.loads`` that refuses NaN/Infinity and says where, in one line.

Its own module (standard library only) so that the readers of files that need only JSON
(``formats.qgc_plan``, ``formats.gcs_import``) do not load the GeoJSON reader's geometry
stack (shapely, pyproj): ``protean-mav upload`` reads a .plan and is timed from process
start to done (BENCHMARKS "ftp").
"""

from __future__ import annotations

import json
from typing import Any

from ..errors import MissionInputError


class NonFiniteLiteral(ValueError):
    """NaN / Infinity / -Infinity met while parsing JSON."""


def reject_constant(token: str):
    raise NonFiniteLiteral(token)


def loads_json(text: str, source: str) -> Any:
    """``json.loads`` that rejects NaN/Infinity (Python accepts them, JSON does not)."""
    try:
        return json.loads(text, parse_constant=reject_constant)
    except json.JSONDecodeError as exc:
        raise MissionInputError(
            f"{source}: not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})"
        ) from None
    except NonFiniteLiteral as exc:
        line, col = _locate(text, str(exc))
        raise MissionInputError(
            f"{source}: not valid JSON: {exc} is not a JSON number (line {line}, column {col})"
        ) from None
    except ValueError as exc:  # e.g. an integer literal with thousands of digits
        raise MissionInputError(f"{source}: not valid JSON: {str(exc)[:120]}") from None
    except RecursionError:
        raise MissionInputError(f"{source}: not valid JSON: nested too deeply") from None


def _locate(text: str, token: str) -> tuple[int, int]:
    """Line/column (1-based) of the first bare ``token`` (outside strings) in ``text``."""
    in_string = escaped = False
    line, col = 1, 1
    i = 0
    while i < len(text):
        ch = text[i]
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif text.startswith(token, i):
            return line, col
        if ch == "\n":
            line, col = line + 1, 1
        else:
            col += 1
        i += 1
    return line, col
