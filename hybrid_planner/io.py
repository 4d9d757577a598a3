"""Files: reading inputs into one clear InputError when they cannot be read, and writing
outputs so that nothing is ever half-written (temp file, then rename); and the text safety
of every name that ends up in a file, a path or a terminal (`control_character`)."""

from __future__ import annotations

import json
import math
import os
import tempfile
import tomllib
import unicodedata
from pathlib import Path
from typing import Any

from .errors import InputError


def control_character(text: str, allow: str = "") -> str | None:
    """The first control character of `text` (C0/C1 controls, surrogates, line and paragraph
    separators, bidirectional overrides), if any.

    Names end up in SVG/XML, HTML, file names and terminals: a NUL or an escape sequence there
    breaks files or misleads the reader, so they are refused at load. Joiners (ZWJ, ZWNJ) that
    some scripts need stay allowed.
    """
    for ch in text:
        if ch in allow:
            continue
        if unicodedata.category(ch) in ("Cc", "Cs", "Zl", "Zp") or ch in _BIDI_CONTROLS \
                or _noncharacter(ch):
            return ch
    return None


#: Every bidirectional control (the marks, embeddings, overrides and isolates, and the Arabic
#: letter mark): each can make a name read otherwise than it is.
_BIDI_CONTROLS = frozenset("\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067"
                           "\u2068\u2069")


def _noncharacter(ch: str) -> bool:
    """Unicode's 66 non-characters (U+FDD0..U+FDEF and the last two of every plane)."""
    cp = ord(ch)
    return 0xFDD0 <= cp <= 0xFDEF or (cp & 0xFFFE) == 0xFFFE


def _clean(value: Any) -> Any:
    """JSON has no inf/nan: write them as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def write_text(path: str | Path, text: str | bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(text.encode() if isinstance(text, str) else text)
        os.chmod(tmp, 0o644)  # mkstemp makes files private; outputs are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def dumps_strict(data: Any, indent: int | None = 1) -> str:
    """JSON text with inf and nan as null: readers such as QGroundControl refuse the
    Infinity and NaN that Python would write."""
    return json.dumps(_clean(data), indent=indent, allow_nan=False)


def write_json(path: str | Path, data: Any) -> None:
    write_text(path, dumps_strict(data) + "\n")


def _probe(folder: Path) -> str | None:
    """Why no file can be created in `folder` (an existing directory), or None if one can."""
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".probe.")
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    os.close(fd)
    os.unlink(tmp)
    return None


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and not p.is_symlink() and p != p.parent:
        p = p.parent
    return p


def _refuse_controls(path: str | Path, option: str) -> None:
    """An output path with a control or bidirectional character is refused, as names are: a
    folder called 'bad\x01name' is made without a word, and then listed as 'badname'."""
    bad = control_character(str(path))
    if bad is not None:
        raise InputError(option, repr(str(path)), f"contains the control character {bad!r}")


def check_output_dir(path: str | Path, option: str = "--out") -> None:
    """Refuse, before any work, an output folder that could not be written: an existing file,
    a path under a file, a place without write permission. Nothing is created."""
    _refuse_controls(path, option)
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise InputError(option, str(path), "is an existing file, not a folder")
    base = _nearest_existing(target)
    if not base.is_dir():
        raise InputError(option, str(path), f"lies under {str(base)!r}, which is a file")
    reason = _probe(base)
    if reason is not None:
        raise InputError(option, str(path), f"cannot be written ({reason} in {str(base)!r})")


def check_output_file(path: str | Path, option: str = "--out") -> None:
    """Refuse, before any work, an output file that could not be written (see check_output_dir);
    an existing directory is refused too: a file name is needed."""
    _refuse_controls(path, option)
    target = Path(path)
    if target.is_dir():
        raise InputError(option, str(path), "is an existing folder; give a file name")
    if str(path).endswith(("/", os.sep)):
        raise InputError(option, str(path), "names a folder; give a file name")
    check_output_dir(target.parent, option)


def check_not_input(output: str | Path, inputs, option: str = "--out") -> None:
    """Refuse an output that is one of the inputs (the same file, by any path to it): writing
    it would lose the input."""
    out = Path(output)
    for given in inputs:
        if given is None:
            continue
        p = Path(given)
        try:
            same = out.exists() and p.exists() and os.path.samefile(out, p)
        except OSError:
            same = False
        if same or out.resolve() == p.resolve():
            raise InputError(option, str(output), f"is the input {str(given)!r}: choose another "
                             "path (nothing was written)")


def read_text_file(path: str | Path) -> str:
    """A UTF-8 text file, or one InputError naming it and why it cannot be read."""
    source = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise InputError(source, "", "no such file") from None
    except IsADirectoryError:
        raise InputError(source, "", "is a directory, not a file") from None
    except OSError as exc:
        raise InputError(source, "", f"cannot be read ({exc.strerror or exc.__class__.__name__})") from None
    # A byte-order mark (Excel's CSV, Notepad, Windows tools' UTF-16 KML) is not part of the
    # text; without one the file must be UTF-8.
    encoding = "utf-16" if raw[:2] in (b"\xff\xfe", b"\xfe\xff") else "utf-8-sig"
    try:
        return raw.decode(encoding)
    except UnicodeDecodeError as exc:
        raise InputError(source, "", f"is not {encoding.removesuffix('-sig').upper()} text "
                         f"(byte {exc.start}); save it as UTF-8") from None


def parse_toml(text: str, source: str) -> dict:
    """A TOML document, or one InputError saying where it breaks."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(source, "", f"is not valid TOML: {exc}") from None
    except RecursionError:
        raise InputError(source, "", "is nested too deeply to be read") from None


def parse_json_object(text: str, source: str) -> dict:
    """A JSON document that must be an object, or one InputError saying where it breaks."""
    def no_constant(name: str):
        raise ValueError(f"{name} is not JSON")

    try:
        # Strict JSON: Python reads NaN and Infinity, which QGroundControl and RFC 8259 refuse.
        data = json.loads(text, parse_constant=no_constant)
    except json.JSONDecodeError as exc:
        raise InputError(source, "", f"is not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except ValueError as exc:
        raise InputError(source, "", f"is not valid JSON ({exc})") from None
    except RecursionError:
        raise InputError(source, "", "is nested too deeply to be read") from None
    if not isinstance(data, dict):
        raise InputError(source, "", "must be a JSON object")
    return data
