"""Joint logs of a periodic legged robot: the file format of offline classification.

A log is time ``t`` [s] and C joint channels sampled at the same times, with optionally:

- a reference per channel (what the clock or CPG commanded), column ``<name>.ref``; the
  marker then uses the error ``<name> - <name>.ref`` as the paper's Eq. 8 does;
- ``phase``: the clock's phase in cycles, wrapping from 1 to 0 or counting up (a stride
  starts where its integer part steps);
- ``label``: the ground of each row (text); or one label for the whole log (``# label: sand``
  in a CSV header, the ``label`` array of an NPZ, or the folder the log sits in);
- ``gait.t_c``, ``gait.duty``, ``gait.phi_s``, ``gait.phi_0``: the Buehler clock of each row
  (the env's own logs, ``rhex_gym.bridge.walk_logs``).

CSV: ``# key: value`` comment lines (``period [s]``, ``label``), then a header row, then one
row per sample, separated by commas, tabs, semicolons or spaces. Rows with a missing cell
(empty, nan, NA, null) or repeating a time are dropped and rows out of time order sorted,
with a warning (``meta`` counts them). Another robot's CSV is read with a
``LogFormat``: its time column and unit (s, ms, us, ns), its joint channels (names or
patterns; at most 24), and its phase (cycles, rad or deg) and label columns. NPZ: arrays
``t`` (n,), ``channels`` (n, C), ``names`` (C,), and optionally ``refs`` (n, C, NaN where a
channel has none), ``phase`` (n,), ``row_labels`` (n,), ``gait`` (n, 4), ``label`` and
``period`` (scalars).
"""

from __future__ import annotations

import csv
import fnmatch
import io
import math
import os
import warnings
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .failures import LogError, failure  # noqa: F401 (LogError: io's error, as before)

PHASE, LABEL, TIME = "phase", "label", "t"
GAIT_COLUMNS = ("gait.t_c", "gait.duty", "gait.phi_s", "gait.phi_0")
REF_SUFFIX = ".ref"
MAX_CHANNELS = 24


@dataclass
class JointLog:
    """One log. Arrays share their first axis (n samples); ``refs`` holds NaN for channels
    without a reference."""

    t: np.ndarray  # (n,) [s], strictly increasing
    channels: np.ndarray  # (n, C)
    names: tuple[str, ...]  # (C,) channel names
    refs: np.ndarray | None = None  # (n, C) or None
    phase: np.ndarray | None = None  # (n,) [cycles]
    row_labels: np.ndarray | None = None  # (n,) str
    gait: np.ndarray | None = None  # (n, 4)
    label: str | None = None  # the log's ground, if one
    period: float | None = None  # the gait period [s], if known
    source: str = "<memory>"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=np.float64)
        self.channels = np.asarray(self.channels, dtype=np.float64)
        if self.channels.ndim == 1:
            self.channels = self.channels[:, None]
        self.names = tuple(str(n) for n in self.names)
        validate(self)

    @property
    def rate(self) -> float:
        """Median sample rate [Hz]."""
        return float(1.0 / np.median(np.diff(self.t)))

    def errors(self) -> np.ndarray:
        """(n, C): each channel minus its reference where it has one (Eq. 8), else itself."""
        if self.refs is None:
            return self.channels
        return np.where(np.isnan(self.refs), self.channels, self.channels - self.refs)


def _fail(log: JointLog | str, msg: str) -> LogError:
    src = log if isinstance(log, str) else log.source
    return LogError(f"{src}: {msg}")


def validate(log: JointLog) -> None:
    t, x = log.t, log.channels
    n = len(t)
    if t.ndim != 1 or n < 4:
        raise _fail(log, f"'t' must hold at least 4 samples, got shape {t.shape}")
    if x.ndim != 2 or len(x) != n:
        raise _fail(log, f"'channels' must have shape (n={n}, C), got {x.shape}")
    c = x.shape[1]
    if not 1 <= c <= MAX_CHANNELS:
        raise _fail(log, f"a log has 1 to {MAX_CHANNELS} channels, got {c}")
    if len(log.names) != c or len(set(log.names)) != c:
        raise _fail(log, f"'names' must be {c} distinct channel names, got {log.names}")
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise _fail(log, f"'t' at row {i} is {float(t[i])!r}; times must be finite")
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0])
        raise _fail(log, f"'t' must increase strictly: row {i + 1} is {float(t[i + 1])!r} after "
                         f"{float(t[i])!r}")
    bad = ~np.isfinite(x)
    if bad.any():
        i, j = (int(v) for v in np.argwhere(bad)[0])
        raise _fail(log, f"channel {log.names[j]!r} at row {i} is {float(x[i, j])!r}; "
                         "channels must be finite")
    for name, arr, width in (("refs", log.refs, c), ("gait", log.gait, 4)):
        if arr is not None:
            arr = np.asarray(arr, dtype=np.float64)
            if arr.shape != (n, width):
                raise _fail(log, f"{name!r} must have shape ({n}, {width}), got {arr.shape}")
            setattr(log, name, arr)
    if log.phase is not None:
        log.phase = np.asarray(log.phase, dtype=np.float64)
        if log.phase.shape != (n,) or not np.all(np.isfinite(log.phase)):
            raise _fail(log, f"'phase' must be {n} finite values [cycles]")
    if log.row_labels is not None:
        log.row_labels = np.asarray(log.row_labels).astype(str)
        if log.row_labels.shape != (n,):
            raise _fail(log, f"'label' must have one value per row ({n}), got "
                             f"{log.row_labels.shape}")
    if log.period is not None and not (math.isfinite(log.period) and log.period > 0):
        raise _fail(log, f"'period' must be a positive number of seconds, got {log.period!r}")


# -- CSV ---------------------------------------------------------------------------------------
def _meta_lines(text: str) -> tuple[dict[str, str], list[str], list[int]]:
    """The ``# key: value`` header lines, the other non-blank lines, and their line numbers
    in the file (from 1), so that an error names the line."""
    meta, body, numbers = {}, [], []
    for n, line in enumerate(text.splitlines(), 1):
        if line.startswith("#"):
            key, sep, value = line[1:].partition(":")
            if sep:
                meta[key.strip()] = value.strip()
        elif line.strip():
            body.append(line)
            numbers.append(n)
    return meta, body, numbers


MISSING = ("", "nan", "na", "n/a", "null", "none", "-")  # cells read as a missing value


def _float_column(path: str, name: str, values: list[str],
                  lines: list[int] | None = None) -> np.ndarray:
    """The column as floats, a missing cell (``MISSING``) as NaN; a cell that is neither
    stops it, naming the file, the column, the data row (from 0), its line and the value."""
    out = np.empty(len(values))
    for i, v in enumerate(values):
        try:
            out[i] = float(v)
        except ValueError:
            if v.strip().lower() not in MISSING:
                where = "" if lines is None else f" (line {lines[i]} of the file)"
                raise LogError(f"{path}: column {name!r} row {i} is {v!r}, not a "
                               f"number{where}") from None
            out[i] = np.nan
    return out


def _is_numeric(values: list[str]) -> bool:
    for v in values:
        try:
            float(v)
        except ValueError:
            if v.strip().lower() not in MISSING:
                return False
    return True


def _is_text(values: list[str]) -> bool:
    """A column of words (a status or a note), not a channel: no cell is a number."""
    for v in values:
        try:
            float(v)
        except ValueError:
            continue
        return False
    return True


def clean_rows(path: str, t: np.ndarray, x: np.ndarray, extra: dict[str, np.ndarray | None]
               ) -> tuple[np.ndarray, np.ndarray, dict, dict[str, int]]:
    """What real logs need before use: rows sorted by time, repeated times dropped (the first
    kept), and rows with a missing time or channel value dropped; each counted and warned
    about. More than half the rows lost is an error."""
    n = len(t)
    keep = np.isfinite(t) & np.all(np.isfinite(x), axis=1)
    for key in ("phase", "refs_present"):
        if extra.get(key) is not None:
            keep &= np.isfinite(extra[key]).reshape(n, -1).all(axis=1)
    counts = {"missing": int(n - keep.sum())}
    order = np.flatnonzero(keep)
    order = order[np.argsort(t[order], kind="stable")]
    counts["unsorted"] = int(np.any(np.diff(order) < 0))
    dup = np.concatenate([[False], np.diff(t[order]) == 0])[:len(order)]
    counts["repeated_times"] = int(dup.sum())
    order = order[~dup]
    if len(order) < n / 2:
        raise LogError(f"{path}: {n - len(order)} of {n} rows have a missing value or a "
                       "repeated time")
    said = [f"{counts['missing']} rows with a missing value dropped"] * bool(counts["missing"])
    said += [f"{counts['repeated_times']} rows repeating a time dropped"] * \
        bool(counts["repeated_times"])
    said += ["rows sorted by time"] * counts["unsorted"]
    if said:
        warnings.warn(f"{path}: " + "; ".join(said), UserWarning, stacklevel=3)
    out = {k: (None if v is None else v[order]) for k, v in extra.items()
           if k != "refs_present"}
    return t[order], x[order], out, counts


def _period_from(meta: dict, path: str) -> float | None:
    for key in ("period [s]", "period"):
        if key in meta:
            try:
                return float(meta[key])
            except ValueError:
                raise LogError(f"{path}: header '{key}' is {meta[key]!r}, not a number of "
                               "seconds") from None
    return None


TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
PHASE_UNITS = {"cycles": 1.0, "rad": 1.0 / (2 * math.pi), "deg": 1.0 / 360.0}
TIME_NAMES = ("t", "time", "timestamp", "t [s]", "time [s]", "time_s")


@dataclass
class LogFormat:
    """How to read another robot's CSV log: which column is time and in what unit, which
    columns are the joint channels (names or fnmatch patterns; default: every other numeric
    column), and the names and units of the phase and label columns."""

    time_column: str | None = None  # None: the first of TIME_NAMES (any case) present
    time_unit: str = "s"
    channels: tuple[str, ...] | None = None
    phase_column: str = PHASE
    phase_unit: str = "cycles"
    label_column: str = LABEL

    def __post_init__(self) -> None:
        if self.time_unit not in TIME_UNITS:
            raise LogError(f"time_unit must be one of {sorted(TIME_UNITS)}, got "
                           f"{self.time_unit!r}")
        if self.phase_unit not in PHASE_UNITS:
            raise LogError(f"phase_unit must be one of {sorted(PHASE_UNITS)}, got "
                           f"{self.phase_unit!r}")


def _delimiter(header: str) -> str | None:
    """Commas, tabs or semicolons, whichever the header has; None: runs of spaces."""
    for d in (",", "\t", ";"):
        if d in header:
            return d
    return None


def _time_column(path: str, header: list[str], fmt: LogFormat) -> str:
    if fmt.time_column is not None:
        if fmt.time_column not in header:
            raise LogError(f"{path}: no time column {fmt.time_column!r} (columns: {header})")
        return fmt.time_column
    lower = {h.lower(): h for h in header}
    for name in TIME_NAMES:
        if name in lower:
            return lower[name]
    raise LogError(f"{path}: no time column (one of {list(TIME_NAMES)}, or give its name: "
                   f"time_column / --time-column; columns: {header})")


def _pick_channels(path: str, cols: dict[str, list[str]], fmt: LogFormat,
                   lines: list[int] | None = None) -> list[str]:
    """The channel columns: those ``fmt.channels`` names, else every numeric column. Without
    ``fmt.channels``, a column of numbers with a cell that is not one stops the read, naming
    it (it is a channel with a bad cell, not a column to leave out); a column of words
    only (no cell a number) is left out with a warning."""
    if fmt.channels is None:
        names = [h for h in cols if not h.endswith(REF_SUFFIX)]
        text = [h for h in names if not _is_numeric(cols[h])]
        for h in text:
            if not _is_text(cols[h]) or len(text) == len(names):  # say where
                _float_column(path, h, cols[h], lines)
        if text:
            warnings.warn(f"{path}: columns {text} are not numbers; left out of the channels",
                          UserWarning, stacklevel=4)
        return [h for h in names if h not in text]
    names = []
    for pattern in fmt.channels:
        hit = [h for h in cols if fnmatch.fnmatchcase(h, pattern) and not h.endswith(REF_SUFFIX)]
        if not hit:
            raise LogError(f"{path}: channel {pattern!r} matches no column (columns: "
                           f"{list(cols)})")
        names += [h for h in hit if h not in names]
    return names


def read_csv_log(path: str | Path, label: str | None = None,
                 fmt: LogFormat | None = None) -> JointLog:
    fmt = fmt or LogFormat()
    path = str(path)
    raw = Path(path).read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")  # numbers are ASCII either way; names may be Latin-1
    meta, body, numbers = _meta_lines(text)
    if not body:
        raise LogError(f"{path}: no header row")
    delim = _delimiter(body[0])
    rows = [line.split() for line in body] if delim is None else \
        list(csv.reader(body, delimiter=delim))
    header = [h.strip() for h in rows[0]]
    data = rows[1:]
    lines = numbers[1:]  # each data row's line in the file
    if not data:
        raise LogError(f"{path}: a header and no data rows: at least 4 samples are needed")
    for i, r in enumerate(data):
        if len(r) != len(header):
            raise LogError(f"{path}: data row {i} has {len(r)} fields, the header "
                           f"{len(header)} (line {lines[i]})")
    cols = {h: [r[j].strip() for r in data] for j, h in enumerate(header)}
    tname = _time_column(path, header, fmt)
    t = _float_column(path, tname, cols.pop(tname), lines) * TIME_UNITS[fmt.time_unit]
    phase = _float_column(path, fmt.phase_column, cols.pop(fmt.phase_column), lines) * \
        PHASE_UNITS[fmt.phase_unit] if fmt.phase_column in cols else None
    row_labels = np.array(cols.pop(fmt.label_column)) if fmt.label_column in cols else None
    gait = None
    if any(g in cols for g in GAIT_COLUMNS):
        missing = [g for g in GAIT_COLUMNS if g not in cols]
        if missing:
            raise LogError(f"{path}: gait columns {missing} are missing")
        gait = np.stack([_float_column(path, g, cols.pop(g), lines) for g in GAIT_COLUMNS],
                        axis=1)
    names = _pick_channels(path, cols, fmt, lines)
    orphans = [h for h in cols if h.endswith(REF_SUFFIX) and h[:-len(REF_SUFFIX)] not in cols]
    if orphans:
        raise LogError(f"{path}: reference columns {orphans} have no channel of their name")
    if len(names) > MAX_CHANNELS:
        raise LogError(f"{path}: {len(names)} channel columns, at most {MAX_CHANNELS}; pick "
                       "the joint channels (channels= / --channels NAME_OR_PATTERN ...)")
    x = np.stack([_float_column(path, h, cols[h], lines) for h in names], axis=1) if names else \
        np.zeros((len(t), 0))
    refs = present = None
    if any(h + REF_SUFFIX in cols for h in names):
        refs = np.stack([_float_column(path, h + REF_SUFFIX, cols[h + REF_SUFFIX], lines)
                         if h + REF_SUFFIX in cols else np.full(len(t), np.nan)
                         for h in names], axis=1)
        present = refs[:, [h + REF_SUFFIX in cols for h in names]]
    if row_labels is not None:
        row_labels = np.where(np.char.lower(row_labels) == "nan", "", row_labels)
    t, x, extra, counts = clean_rows(path, t, x, {"refs": refs, "phase": phase,
                                                  "row_labels": row_labels, "gait": gait,
                                                  "refs_present": present})
    meta = {**meta, **{f"rows_{k}": v for k, v in counts.items()}}
    return JointLog(t, x, tuple(names), extra["refs"], extra["phase"], extra["row_labels"],
                    extra["gait"], label or meta.get("label") or None, _period_from(meta, path),
                    path, meta)


def write_csv_log(log: JointLog, path: str | Path) -> None:
    """Write atomically (a temporary file, then renamed); floats round-trip exactly."""
    buf = io.StringIO()
    if log.label is not None:
        buf.write(f"# label: {log.label}\n")
    if log.period is not None:
        buf.write(f"# period [s]: {log.period!r}\n")
    cols: list[tuple[str, np.ndarray]] = [(TIME, log.t)]
    if log.phase is not None:
        cols.append((PHASE, log.phase))
    for j, name in enumerate(log.names):
        cols.append((name, log.channels[:, j]))
        if log.refs is not None and not np.isnan(log.refs[:, j]).all():
            cols.append((name + REF_SUFFIX, log.refs[:, j]))
    if log.gait is not None:
        cols += [(g, log.gait[:, i]) for i, g in enumerate(GAIT_COLUMNS)]
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([c for c, _ in cols] + ([LABEL] if log.row_labels is not None else []))
    values = [[repr(float(v)) for v in col] for _, col in cols]
    for i in range(len(log.t)):
        w.writerow([v[i] for v in values] + ([log.row_labels[i]] if log.row_labels is not None
                                             else []))
    _write_atomic(Path(path), buf.getvalue().encode())


# -- NPZ ---------------------------------------------------------------------------------------
def read_npz_log(path: str | Path, label: str | None = None) -> JointLog:
    path = str(path)
    try:
        z = np.load(path, allow_pickle=False)
        z.files  # noqa: B018 - a truncated archive fails here or on the first array
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as e:
        raise LogError(f"{path}: not a readable .npz ({type(e).__name__}: {e})") from None
    for key in (TIME, "channels"):
        if key not in z:
            raise LogError(f"{path}: no array {key!r} (arrays: {sorted(z.files)})")
    x = z["channels"]
    names = tuple(z["names"]) if "names" in z else \
        tuple(f"q{i}" for i in range(x.shape[1] if x.ndim == 2 else 1))

    def get(key):
        return z[key] if key in z else None

    file_label = str(z["label"]) if "label" in z else None
    period = float(z["period"]) if "period" in z else None
    t = np.asarray(z[TIME], dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or len(x) != len(t):
        raise LogError(f"{path}: 'channels' must have shape (n={len(t)}, C), got {x.shape}")
    refs = get("refs")
    present = None if refs is None else refs[:, ~np.isnan(refs).all(axis=0)]
    t, x, extra, counts = clean_rows(path, t, x, {"refs": refs, "phase": get(PHASE),
                                                  "row_labels": get("row_labels"),
                                                  "gait": get("gait"), "refs_present": present})
    return JointLog(t, x, names, extra["refs"], extra["phase"], extra["row_labels"],
                    extra["gait"], label or file_label, period, path,
                    {f"rows_{k}": v for k, v in counts.items()})


def write_npz_log(log: JointLog, path: str | Path) -> None:
    arrays = {TIME: log.t, "channels": log.channels, "names": np.array(log.names)}
    for key in ("refs", "phase", "row_labels", "gait"):
        if getattr(log, key) is not None:
            arrays[key] = getattr(log, key)
    if log.label is not None:
        arrays["label"] = np.array(log.label)
    if log.period is not None:
        arrays["period"] = np.array(log.period)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    _write_atomic(Path(path), buf.getvalue())


def read_log(path: str | Path, label: str | None = None,
             fmt: LogFormat | None = None) -> JointLog:
    """A ``.csv`` or ``.npz`` log; ``label`` (the ground) overrides the file's own; ``fmt``
    says how to read a CSV of another robot (``LogFormat``)."""
    p = Path(path)
    if not p.is_file():
        raise LogError(f"{p}: no such log file")
    if p.suffix.lower() == ".csv":
        return read_csv_log(p, label, fmt)
    if p.suffix.lower() == ".npz":
        return read_npz_log(p, label)
    raise LogError(f"{p}: a log is a .csv or .npz file, got suffix {p.suffix!r}")


def write_log(log: JointLog, path: str | Path) -> None:
    p = Path(path)
    if p.suffix.lower() not in (".csv", ".npz"):
        raise LogError(f"{p}: a log is written as .csv or .npz, got suffix {p.suffix!r}")
    (write_csv_log if p.suffix.lower() == ".csv" else write_npz_log)(log, p)


def read_labelled_logs(paths: list[str | Path], fmt: LogFormat | None = None,
                       failures: list | None = None) -> list[JointLog]:
    """Logs for building a table: files; folders whose name is the ground of the logs in them
    (one folder per ground); or a folder of such ground folders. A log in a ground folder
    whose own label (header or ``label`` column) names another ground is refused: one source
    of truth. ``failures``: a list to which each log that cannot be read is added (a
    ``crossval.LogFailure``) while the rest are read; None: the first stops it all."""

    logs = []
    for path in paths:
        p = Path(path)
        subdirs = sorted(d for d in p.iterdir() if d.is_dir() and not d.name.startswith(".")) \
            if p.is_dir() else []
        if subdirs and not any(f.suffix.lower() in (".csv", ".npz") for f in p.iterdir()):
            logs += read_labelled_logs(subdirs, fmt, failures)
            continue
        if p.is_dir():
            files = sorted(f for f in p.iterdir() if f.suffix.lower() in (".csv", ".npz"))
            if not files:
                e = LogError(f"{p}: a ground folder with no .csv or .npz log")
                if failures is None:
                    raise e
                failures.append(failure(e, str(p)))
                continue
        else:
            files = [p]
        for f in files:
            try:
                log = read_log(f, fmt=fmt)
                if p.is_dir():
                    check_folder_label(log, p.name)
                    log.label = p.name
                logs.append(log)
            except Exception as e:  # noqa: BLE001 - listed with its reason, the rest go on
                if failures is None:
                    raise
                failures.append(failure(e, str(f)))
    return logs


def check_folder_label(log: JointLog, folder: str) -> None:
    """A log in the ground folder ``folder`` must not name another ground in its header or
    its ``label`` column."""
    named = {log.label} if log.label else set()
    if log.row_labels is not None:
        named |= {v for v in np.unique(log.row_labels).tolist() if v}
    other = sorted(named - {folder})
    if other:
        raise LogError(f"{log.source}: its labels say {other} but it sits in the ground folder "
                       f"{folder!r}; one source of truth: rename the folder after the ground, or "
                       "drop the label column and header")


def _write_atomic(path: Path, data: bytes) -> None:
    """Write to a temporary file next to ``path``, then rename it into place; an error names
    ``path``, not the temporary file."""
    tmp = path.with_name(f".{path.name}.partial")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except OSError as e:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:  # its folder is not one: nothing was written
            pass
        raise LogError(f"{path}: cannot write it ({e.strerror or e})") from None
