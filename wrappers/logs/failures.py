"""Why a log is left out: the error a bad log raises, and the one-line reason kept for it."""

from __future__ import annotations

from dataclasses import dataclass


class LogError(ValueError):
    """A log that cannot be read or used; the message names the file, field and value."""


FAILURE_KINDS = (
    ("constant", ("every channel is constant",)),
    ("no period", ("no periodic structure", "no period")),
    ("too short", ("at least 4 samples", "not one complete stride", "samples per stride")),
    ("non-finite", ("must be finite", "missing value", "overflow", "invalid value")),
    ("empty folder", ("a ground folder with no",)),
    ("mixed rates", ("mixed sampling rates",)),
    ("labels disagree", ("one source of truth",)),
    ("channels", ("classifies the env's own logs", "the table's channels", "not an env log",
                  "channels are in another order", "the table has no", "not the other logs'",
                  "a log has 1 to", "channel columns, at most", "gait columns",
                  "reference columns")),
    ("unlabelled", ("no ground label",)),
    ("phase", ("the phase wraps",)),
    ("no fundamental", ("no fundamental",)),
    ("unreadable", ("no header row", "not a number", "fields, the header", "no time column",
                    "not a readable", "no such log", "no array", "matches no column",
                    "not a .csv", "is a .csv or .npz", "Permission", "Error: ")),
)


@dataclass
class LogFailure:
    """A log left out, and why (one line)."""

    source: str
    reason: str

    @property
    def kind(self) -> str:
        """What went wrong, in a word or two (``FAILURE_KINDS``; "other")."""
        for kind, words in FAILURE_KINDS:
            if any(w in self.reason for w in words):
                return kind
        return "other"

    def as_dict(self) -> dict:
        return {"log": self.source, "kind": self.kind, "reason": self.reason}


def failure(e: Exception, source: str) -> LogFailure:
    """The failure of ``source``: the error's message without the file name it starts with,
    on one line."""
    msg = " ".join(str(e).split())
    prefix = f"{source}: "
    if msg.startswith(prefix):
        msg = msg[len(prefix):]
    if not isinstance(e, (LogError, OSError)):
        msg = f"{type(e).__name__}: {msg}"
    return LogFailure(source, msg or type(e).__name__)
