"""Errors that gasbench raises for bad input.

Every error a user can cause is a :class:`GasbenchError` whose message names the file,
key or value at fault and what is allowed.  The CLI prints the message as one line and
exits non-zero; library users catch it (it is also a :class:`ValueError`).
:func:`load_yaml` reads every YAML file the user writes (scenarios, sweep specs, map
yaml, pipe runs), refusing a repeated key instead of keeping the last one silently;
:func:`read_yaml` reads such a file and names it when it is malformed.
"""

from __future__ import annotations

import difflib
import math
import numbers
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml


class _UniqueKeyLoader(yaml.SafeLoader):
    """A SafeLoader that refuses a key repeated within one mapping (a key given next to a
    ``<<`` merge still overrides the merged one, as YAML specifies)."""

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:  # an unhashable key: the base class reports it
                break
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (line {key_node.start_mark.line + 1})", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep)


def load_yaml(text: str) -> Any:
    """``yaml.safe_load`` that refuses duplicate keys (plain YAML keeps the last silently,
    so a repeated ``sensing.radius_m`` would drop the first without a word).  Raises
    ``yaml.YAMLError``; its first line names the key and the line."""
    return yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader: no arbitrary objects


class GasbenchError(ValueError):
    """Bad input: the message says what was wrong and what is allowed."""


class InfeasibleError(GasbenchError):
    """The planning problem has no solution (e.g. a free cell no candidate sees)."""


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest choice, or ``""``."""
    close = difflib.get_close_matches(str(word), list(choices), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def json_value(value: Any, where: str | None = None) -> Any:
    """``value`` as a plain JSON value: numpy scalars and arrays as numbers and lists,
    tuples as lists, a ``str`` subclass (a StrEnum) as its plain string.

    What JSON cannot hold (a YAML date, a mapping with other than string keys) is, with
    ``where``, a :class:`GasbenchError` naming ``where`` (a sweep spec: the ledger stores
    it as JSON and task ids hash it, so a ``repr`` would not be the same task's id in
    every expansion); without it, kept as its ``repr`` and the keys as strings (what a
    plan records of the options its planner was given)."""
    import numpy as np

    def inner(part: str) -> str | None:
        return None if where is None else f"{where}{part}"

    if isinstance(value, np.ndarray | np.generic):
        value = value.tolist()
    if isinstance(value, dict):
        if where is not None and not all(isinstance(k, str) for k in value):
            raise GasbenchError(f"{where} = {value!r} is not allowed; expected a mapping with string keys")
        return {str(k): json_value(v, inner(f".{k}")) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_value(v, inner(f"[{i}]")) for i, v in enumerate(value)]
    if isinstance(value, str):
        return str(value)
    if value is None or isinstance(value, bool | int | float):
        return value
    if where is None:
        return repr(value)
    raise GasbenchError(f"{where} = {value!r} is not allowed; expected a number, string, list, mapping or null "
                        "(quote a date or a time: '2020-01-01')")


def float_text_hint(value: object) -> str:
    """A hint for a number that YAML read as text (YAML 1.1 reads ``1e-3`` so, wanting a
    dot: ``1.0e-3``), to append to the error that refuses ``value``; "" for anything else."""
    if not isinstance(value, str):
        return ""
    try:
        number = float(value)
    except ValueError:
        return ""
    if not math.isfinite(number):
        return ""
    return f" (YAML reads {value} as text; write it with a dot, e.g. 1.0e-3 or 0.001)"


def file_not_found(path: str | os.PathLike, key: str, where: str | os.PathLike = "",
                   value: object = None) -> GasbenchError:
    """The error for a missing file, in the one form every module uses:
    ``"{where}: {key} = {value!r}: file not found: {path}"``.

    Args:
        path: the file looked for (resolved, as opened).
        key: the key, flag or argument that names the file (e.g. ``map.ros``, ``--map``),
            or what the file is when nothing names it (e.g. ``sweep spec``).
        where: the file or context the key was read from; left out when empty.
        value: the name as written, when it differs from ``path`` (a relative path);
            left out when None.
    """
    named = key if value is None else f"{key} = {value!r}"
    head = f"{where}: {named}" if str(where) else named
    return GasbenchError(f"{head}: file not found: {path}")


def read_bytes(path: str | os.PathLike, what: str) -> bytes:
    """The bytes of the file ``path``, or a :class:`GasbenchError` naming it and ``what``
    it should be (e.g. "scenario file") when it is missing, a folder or unreadable."""
    p = Path(path)
    if p.is_dir():
        raise GasbenchError(f"{p}: the {what} is a folder, not a file")
    if not p.exists():
        raise file_not_found(p, what)
    try:
        return p.read_bytes()
    except OSError as exc:
        raise GasbenchError(f"{p}: cannot read the {what} ({exc.strerror or exc})") from None


def read_text(path: str | os.PathLike, what: str) -> str:
    """The UTF-8 text of the file ``path``; like :func:`read_bytes`, and an error naming
    the file when it is not UTF-8 text (e.g. an image passed for a yaml)."""
    data = read_bytes(path, what)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise GasbenchError(f"{Path(path)}: the {what} is not UTF-8 text (byte {exc.start}); "
                            "is it the right file?") from None


def read_yaml(path: str | os.PathLike, what: str) -> Any:
    """The YAML document of the file ``path`` (read by :func:`read_text`, parsed by
    :func:`load_yaml`), or a :class:`GasbenchError` naming the file and the first line of
    the parser's message when it is malformed."""
    text = read_text(path, what)
    try:
        return load_yaml(text)
    except yaml.YAMLError as exc:
        raise GasbenchError(f"{Path(path)}: malformed YAML ({str(exc).splitlines()[0]})") from None


def writable_folder(path: str | os.PathLike, what: str) -> Path:
    """The folder ``path``, created if missing and checked writable, or a
    :class:`GasbenchError` naming it and ``what`` it is for (e.g. "--out") when it is a
    file or cannot be created or written."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise GasbenchError(f"{what} {p} is a file; give a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
        probe = p / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise GasbenchError(f"cannot write to {what} {p}: {exc.strerror or exc}") from None
    return p


def is_finite_number(value: object) -> bool:
    """Whether ``value`` is a real number (not a bool) that is finite as a float; an int
    too large for a float (``10**400``) is not, where ``math.isfinite`` would raise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def check_time_limit(value: float | None, name: str = "time_limit") -> float | None:
    """``value`` [s] unchanged if it is None or a finite number > 0; else a GasbenchError
    naming ``name`` (HiGHS would read NaN as no limit and a negative one as almost none)."""
    if value is not None and not (is_finite_number(value) and value > 0):
        raise GasbenchError(f"{name} must be a finite number of seconds > 0, got {value!r}")
    return value


def require_finite(name: str, value: object) -> float:
    """``float(value)``, or a :class:`GasbenchError` naming ``name`` if it is not a finite number
    (``True``/``False`` are not numbers here)."""
    if isinstance(value, bool):
        raise GasbenchError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise GasbenchError(f"{name} must be a number, got {value!r}") from None
    except OverflowError:  # an int too large for a float
        raise GasbenchError(f"{name} must be finite, got {value!r}") from None
    if not math.isfinite(v):
        raise GasbenchError(f"{name} must be finite, got {value!r}")
    return v
