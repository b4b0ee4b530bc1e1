"""A result cache: a run simulated once is not simulated again.

A result is keyed by the content of what determines it: the experiment as built (robot,
run parameters and condition, after every effect), the numerics that are not in it
(duration, transient, sample rate), what is asked (a summary, a speed) and the model's
own source (every file under ``core/`` and the study modules that build experiments), so
a change of the code or of any parameter is a new key and a stale result is never read.
The simulations are deterministic: a hit is the number the run would give.

The store is ``diskcache`` (SQLite in WAL mode): safe with several processes and threads
writing at once (a sweep's workers, two sweeps), bounded in size with least-recently-used
eviction. Where it lives: ``$MICROWALK_CACHE_DIR``, else ``$XDG_CACHE_HOME/microwalk``
(``~/.cache/microwalk``); ``MICROWALK_CACHE=off`` (or ``--no-cache``) turns it off.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import warnings
from functools import lru_cache
from pathlib import Path

import numpy as np

CACHE_DIR_ENV = "MICROWALK_CACHE_DIR"
CACHE_SWITCH_ENV = "MICROWALK_CACHE"
SIZE_LIMIT_BYTES = 256 * 2**20  # results are a few hundred bytes: about a million of them


@lru_cache(maxsize=1)
def model_version() -> str:
    """A hash of the source that determines results: the model core and how experiments are built."""
    root = Path(__file__).resolve().parents[1]
    files = sorted((root / "core").glob("*.py")) + [root / "studies" / n for n in ("experiment.py", "effects.py")]
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _feed(h, value) -> None:
    """Hash ``value`` by content: dataclasses by their fields, arrays by dtype, shape and bytes."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        h.update(type(value).__name__.encode())
        for f in dataclasses.fields(value):
            h.update(f.name.encode())
            _feed(h, getattr(value, f.name))
    elif isinstance(value, np.ndarray):
        h.update(f"array{value.dtype.str}{value.shape}".encode())
        h.update(np.ascontiguousarray(value).tobytes())
    elif isinstance(value, dict):
        h.update(b"dict")
        for k in sorted(value, key=repr):
            _feed(h, k)
            _feed(h, value[k])
    elif isinstance(value, (list, tuple)):
        h.update(f"seq{len(value)}".encode())
        for v in value:
            _feed(h, v)
    elif value is None or isinstance(value, (bool, int, float, str, np.generic)):
        h.update(f"{type(value).__name__}:{value!r}".encode())
    else:
        raise TypeError(f"cannot key a result on a {type(value).__name__}")


def key(kind: str, *parts) -> str:
    """The content key of a result of ``kind`` computed from ``parts``."""
    h = hashlib.sha256()
    h.update(f"{kind}|{model_version()}".encode())
    for part in parts:
        _feed(h, part)
    return h.hexdigest()


def enabled() -> bool:
    return os.environ.get(CACHE_SWITCH_ENV, "on").lower() not in ("off", "0", "no", "false")


def directory() -> Path:
    if os.environ.get(CACHE_DIR_ENV):
        return Path(os.environ[CACHE_DIR_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "microwalk"


_open: dict[tuple[int, str], object] = {}
_refused: set[str] = set()


def store():
    """This process's handle on the cache (None when it is off or cannot be opened)."""
    if not enabled():
        return None
    where = str(directory())
    handle = _open.get((os.getpid(), where))  # a handle is not carried across fork
    if handle is None:
        import diskcache

        try:
            handle = diskcache.Cache(where, size_limit=SIZE_LIMIT_BYTES, eviction_policy="least-recently-used")
        except Exception as exc:  # noqa: BLE001 - an unwritable place or a damaged database: run without it
            if where not in _refused:
                _refused.add(where)
                warnings.warn(f"the result cache at {where} cannot be used ({exc}); running without it", stacklevel=2)
            return None
        _open[(os.getpid(), where)] = handle
    return handle


def get(k: str):
    s = store()
    if s is None:
        return None
    try:
        return s.get(k)
    except Exception:  # noqa: BLE001 - a damaged cache is a miss, never a wrong result or a failure
        return None


def put(k: str, value) -> None:
    s = store()
    if s is None:
        return
    try:
        s.set(k, value)
    except Exception:  # noqa: BLE001 - a full disk or a damaged cache costs the cache, not the run
        pass
