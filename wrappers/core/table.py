"""The marker lookup table (paper Section IV-A): one entry per (gait, ground).

Each entry holds the mean steady marker (K, 4), the steady markers it was averaged from (used
to train the learned matcher), the gait (t_c, duty, phi_s, phi_0), a terrain id shared by the
entries of the same ground under different gaits, a name and, when known, the ground's
stiffness [N/m]. Saved as ``.npz`` with a JSON metadata record (format version, K, threshold,
robot and simulation parameters); loading checks all of it.
"""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

FORMAT_VERSION = 1

# The tables shipped with the package, by name (``table="grounds"``): every library gait on
# every ground of ``rhex_gym/world/grounds.py`` (``grounds``, the default) or on Table I's.
SHIPPED_TABLES = Path(__file__).resolve().parents[1] / "tables"  # name.npz
DEFAULT_TABLE = SHIPPED_TABLES / "grounds.npz"


def shipped_tables() -> list[str]:
    """Names of the marker tables shipped with the package (``table="table1"``)."""
    return sorted(p.stem for p in SHIPPED_TABLES.glob("*.npz"))


def gait_key(gait: np.ndarray | tuple[float, ...]) -> tuple[float, float, float, float]:
    """Hashable gait identity, rounded to 1e-5 (robust to float32 round trips)."""
    if isinstance(gait, np.ndarray) and gait.dtype.kind == "f" and gait.size == 4:
        raw = (gait.dtype.str, gait.tobytes())
        key = _GAIT_KEYS.get(raw)
        if key is None:
            if len(_GAIT_KEYS) > 4096:  # continuous clocks: keep the cache small
                _GAIT_KEYS.clear()
            key = _GAIT_KEYS[raw] = _gait_key(gait)
        return key
    return _gait_key(gait)


_GAIT_KEYS: dict[tuple[str, bytes], tuple[float, float, float, float]] = {}


def _gait_key(gait) -> tuple[float, float, float, float]:
    g = np.asarray(gait, dtype=np.float64).ravel()
    if g.shape != (4,):
        raise ValueError(f"gait must have 4 components (t_c, duty, phi_s, phi_0), got {g!r}")
    return tuple(round(float(x), 5) for x in g)  # type: ignore[return-value]


@dataclass
class TableEntry:
    marker: np.ndarray  # (K, 4) mean steady marker
    gait: tuple[float, float, float, float]
    terrain_id: int
    name: str
    stiffness: float = math.nan  # [N/m]; nan when unknown (dynamic entries)
    samples: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 4)))  # (S, K, 4)


def _differences(have: Any, want: Any) -> str:
    """The fields where two parameter records differ, as "field: table T, env E"."""
    if not (isinstance(have, dict) and isinstance(want, dict)):
        return f"table {have!r}, env {want!r}"
    fields = sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
    return ", ".join(f"{k}: table {have.get(k)!r}, env {want.get(k)!r}" for k in fields)


class TableError(ValueError):
    """A marker table file that is corrupt or made for other parameters."""


class MarkerTable:
    """Entries plus metadata. ``entries_for(gait)`` gives the entries of one gait."""

    def __init__(self, k: int, metadata: dict[str, Any] | None = None,
                 entries: list[TableEntry] | None = None):
        if k < 1:
            raise ValueError(f"MarkerTable: k must be >= 1, got {k}")
        self.k = int(k)
        self.metadata = dict(metadata or {})
        self.entries: list[TableEntry] = []
        self._indexed_list, self._indexed = None, -1  # entries_for's index: which list, how many
        for e in entries or []:
            self.add(e)

    # -- content --------------------------------------------------------------------------
    def add(self, entry: TableEntry) -> int:
        m = np.asarray(entry.marker, dtype=np.float64)
        if m.shape != (self.k, 4) or not np.all(np.isfinite(m)):
            raise ValueError(f"MarkerTable.add: marker must be a finite ({self.k}, 4) array, "
                             f"got shape {m.shape}")
        entry.marker = m
        entry.gait = gait_key(entry.gait)
        self.entries.append(entry)
        return len(self.entries) - 1

    def entries_for(self, gait) -> list[int]:
        """Indices of the entries of ``gait`` (a new list). Entries are added with ``add``
        (or ``entries`` replaced by another list); an entry changed in place is not seen."""
        key = gait_key(gait)
        if getattr(self, "_indexed_list", None) is not self.entries or \
                self._indexed != len(self.entries):
            self._by_gait: dict[tuple, list[int]] = {}
            for i, e in enumerate(self.entries):
                self._by_gait.setdefault(e.gait, []).append(i)
            self._indexed_list, self._indexed = self.entries, len(self.entries)
        return list(self._by_gait.get(key, ()))

    @property
    def terrain_ids(self) -> list[int]:
        return sorted({e.terrain_id for e in self.entries})

    def terrain_name(self, terrain_id: int) -> str:
        for e in self.entries:
            if e.terrain_id == terrain_id:
                return e.name
        return f"terrain-{terrain_id}"

    def __len__(self) -> int:
        return len(self.entries)

    def __repr__(self) -> str:
        gaits = len({e.gait for e in self.entries})
        return (f"MarkerTable({len(self)} entries, {len(self.terrain_ids)} terrains, "
                f"{gaits} gaits, K={self.k})")

    # -- files ------------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write atomically (temporary file, then rename)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        n_s = max([len(e.samples) for e in self.entries] + [0])
        samples = np.full((len(self), n_s, self.k, 4), np.nan, np.float32)
        for i, e in enumerate(self.entries):
            if len(e.samples):
                samples[i, :len(e.samples)] = e.samples
        meta = dict(self.metadata, format_version=FORMAT_VERSION, k=self.k)
        arrays = {
            "metadata": np.array(json.dumps(meta, sort_keys=True)),
            "markers": np.array([e.marker for e in self.entries]).reshape(-1, self.k, 4),
            "samples": samples,
            "gaits": np.array([e.gait for e in self.entries], np.float64).reshape(-1, 4),
            "terrain_ids": np.array([e.terrain_id for e in self.entries], np.int64),
            "names": np.array([e.name for e in self.entries], dtype=str),
            "stiffness": np.array([e.stiffness for e in self.entries], np.float64),
        }
        tmp = path.with_name(f".{path.name}.tmp.npz")
        np.savez_compressed(tmp, **arrays)
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path, expect: dict[str, Any] | None = None) -> MarkerTable:
        """Load a table; ``expect`` maps metadata keys to required values (for example the
        robot and simulation parameters the table will be used with)."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
            if "metadata" not in data and "meta" in data and \
                    '"log_table"' in str(data["meta"]):
                raise TableError(f"{path} is a log table (made by rhex-logs build), for "
                                 "classifying joint logs with rhex-logs classify; the env's "
                                 "strides need a marker table (rhex-gym build-table, rhex-gym "
                                 "calibrate, or a shipped one: table='grounds')")
            if "metadata" not in data:
                raise TableError(f"marker table {path}: not a marker table (no 'metadata' "
                                 f"array; it holds {sorted(data)})")
            meta = json.loads(str(data["metadata"]))
        except (FileNotFoundError, TableError):
            raise
        except ValueError as e:
            if not zipfile.is_zipfile(path):  # np.load took it for a pickle or a .npy
                raise TableError(f"marker table {path}: not an .npz file (a marker table is the "
                                 "zip archive of arrays that MarkerTable.save and rhex-gym "
                                 "build-table write)") from None
            raise TableError(f"marker table {path}: cannot be read ({type(e).__name__}: {e})") \
                from None
        except Exception as e:  # noqa: BLE001 - any decoding failure is a corrupt file
            raise TableError(f"marker table {path}: cannot be read ({type(e).__name__}: {e})") \
                from None
        required = ("markers", "samples", "gaits", "terrain_ids", "names", "stiffness")
        missing = [k for k in required if k not in data]
        if missing:
            raise TableError(f"marker table {path}: missing arrays {missing}")
        if not isinstance(meta, dict):
            raise TableError(f"marker table {path}: metadata must be a JSON object, got "
                             f"{type(meta).__name__}")
        kinds = {"markers": "f", "samples": "f", "gaits": "f", "stiffness": "f",
                 "terrain_ids": "i", "names": "U"}
        wrong = [k for k, kind in kinds.items() if data[k].dtype.kind != kind]
        if wrong:
            raise TableError(f"marker table {path}: arrays {wrong} have the wrong type")
        if meta.get("format_version") != FORMAT_VERSION:
            raise TableError(f"marker table {path}: format_version "
                             f"{meta.get('format_version')!r}, this code reads {FORMAT_VERSION}")
        k = meta.get("k")
        n = len(data["markers"])
        shapes_ok = (isinstance(k, int) and data["markers"].shape == (n, k, 4)
                     and data["gaits"].shape == (n, 4) and len(data["terrain_ids"]) == n
                     and len(data["names"]) == n and len(data["stiffness"]) == n
                     and data["samples"].shape[0] == n and data["samples"].shape[2:] == (k, 4))
        if not shapes_ok or not np.all(np.isfinite(data["markers"])):
            raise TableError(f"marker table {path}: arrays have inconsistent shapes or "
                             "non-finite markers")
        stiff = data["stiffness"]
        if not np.all(np.isfinite(data["gaits"])) or np.any(stiff[np.isfinite(stiff)] <= 0) \
                or np.any(np.isinf(stiff)):
            raise TableError(f"marker table {path}: gaits must be finite and stiffness > 0 "
                             "(or nan for unknown)")
        for key, want in (expect or {}).items():
            have = meta.get(key)
            if have != want:
                way = ("give the env the table's robot (gym.make(..., robot=...), rhex-gym "
                       "classify --robot ...), or calibrate a table for this one (rhex-gym "
                       "calibrate --robot ...)" if key == "robot" else
                       f"give the env the table's {key} (gym.make(..., {key}=...)), or build "
                       "a table for this one (rhex-gym build-table)")
                raise TableError(f"marker table {path} was made for another {key}: "
                                 f"{_differences(have, want)}; {way}")
        table = cls(k, {kk: v for kk, v in meta.items() if kk not in ("format_version", "k")})
        for i in range(n):
            s = data["samples"][i]
            s = s[np.all(np.isfinite(s), axis=(1, 2))].astype(np.float64)
            table.add(TableEntry(data["markers"][i], tuple(data["gaits"][i]),
                                 int(data["terrain_ids"][i]), str(data["names"][i]),
                                 float(data["stiffness"][i]), s))
        return table
