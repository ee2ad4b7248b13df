"""Reading the files a user hands in (drone profiles, energy models): bounded and strict.

A hostile or broken file must give a one-line error that names it, never a traceback,
and must not take the process's memory or stack. :func:`read_json` reads at most
:data:`MAX_JSON_BYTES`, strict UTF-8, at most :data:`MAX_JSON_DEPTH` levels of arrays
and objects, numbers of at most :data:`MAX_NUMBER_CHARS` characters, and refuses a
pickle with the reason. Values are checked by their readers (a profile's or a model's
fields must be finite, so ``NaN``, ``Infinity`` and ``1e999`` are refused there, naming
the field).

>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "x.json"
>>> _ = path.write_text('{"a": [1, 2.5]}')
>>> read_json(path, what="drone profile", error=ValueError)
{'a': [1, 2.5]}
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

MAX_JSON_BYTES = 1 << 20
MAX_JSON_DEPTH = 32
MAX_NUMBER_CHARS = 64
PICKLE_MAGIC = (b"\x80\x02", b"\x80\x03", b"\x80\x04", b"\x80\x05")


def is_pickle(head: bytes) -> bool:
    """Whether a file starting with ``head`` is a Python pickle (protocol 2 or later)."""
    return head[:2] in PICKLE_MAGIC


def read_bounded(path: Path, *, limit: int, what: str, error: type[Exception]) -> bytes:
    """The bytes of ``path``, refusing a file over ``limit`` bytes before reading it all."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(limit + 1)
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror}") from None
    if len(raw) > limit:
        raise error(f"{path}: {what} larger than {limit} bytes; refusing to read it")
    return raw


def _depth(text: str) -> int:
    """The deepest nesting of arrays and objects outside strings."""
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


def read_json(path: str | Path, *, what: str, error: type[Exception]) -> Any:
    """The JSON document in ``path``; every defect is one ``error`` naming the file."""
    path = Path(path)
    raw = read_bounded(path, limit=MAX_JSON_BYTES, what=what, error=error)
    if is_pickle(raw):
        raise error(f"{path}: a Python pickle, not a JSON {what}; pickles are never loaded "
                    "(they can run code)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start}); a {what} is a JSON "
                    "file") from None
    if _depth(text) > MAX_JSON_DEPTH:
        raise error(f"{path}: nested deeper than {MAX_JSON_DEPTH} levels; not a {what}")

    def number(kind: type[int] | type[float]) -> Any:
        def parse(token: str) -> int | float:
            if len(token) > MAX_NUMBER_CHARS:
                raise ValueError(f"a number of {len(token)} characters (at most "
                                 f"{MAX_NUMBER_CHARS})")
            return kind(token)
        return parse

    try:
        return json.loads(text, parse_int=number(int), parse_float=number(float))
    except json.JSONDecodeError as exc:
        raise error(f"{path}: not JSON ({exc.msg}, line {exc.lineno})") from None
    except (ValueError, RecursionError) as exc:
        raise error(f"{path}: not a {what} ({exc})") from None
