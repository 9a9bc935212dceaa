"""kitt10's AMOS II hexapod runs (github.com/kitt10/master_thesis_2016) as ``rhex-logs`` logs,
and the benchmark of the log classifier on them (issue 35; ``results/kitt10.json``).

The repository has no licence: its data is converted to a folder outside this repository and
never committed. Its data was deleted at HEAD; it is read from a commit that has it
(``d435310166f6``) with ``git ls-tree`` and ``git cat-file``, from a clone or a bare mirror.

- ``data/no_noise/nn_<ground>/*_tripod_jobNNNNN.txt`` (clean) and
  ``data/noise_10p/n10p_<ground>/...`` (the ground's contact parameters perturbed by +-10%
  once per run). Each run is stored twice, a raw dump (3-digit job) and a cleaned copy
  (5-digit job) with the same bytes: the 5-digit copies are taken, de-duplicated by blob id.
- ``tiles`` is dropped (it cannot be told from ``ice``, as in the thesis): 14 grounds.
- A row is ``step;`` 18 joint angles [rad] (TC, CTr, FTi joints of legs R0 R1 R2 L0 L1 L2),
  6 foot contacts; 10 Hz.

Written as ``OUT/<noise>/<ground>/<job>.csv`` with header ``t,TC_R0,...,FTi_L2`` and
``t = (step - 1) * 0.1`` s (the judged layout), and with the contacts appended
(``contact_R0`` ...) under ``OUT/contacts/<noise>/<ground>/<job>.csv``. Then
``rhex-logs crossval DIR --folds 5`` with the CLI's defaults (no ``--period``) on each set:
clean and noisy, angles only and angles + contacts; the JSON keeps per set the per-log and
per-stride accuracy, per ground, the confusion matrix, the logs lost with their reasons,
what the defaults chose, and the wall time.

    python experiments/kitt10.py --repo /path/to/clone --commit d435310166f6 \
        --out /work/kitt10_csv --baseline --json results/kitt10.json

Run with the package of another version on ``PYTHONPATH`` (``--skip-convert``), it measures
that version's defaults on the same logs (``results/kitt10_0.10.0.json``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

LEGS = ("R0", "R1", "R2", "L0", "L1", "L2")
ANGLES = tuple(f"{j}_{leg}" for j in ("TC", "CTr", "FTi") for leg in LEGS)
CONTACTS = tuple(f"contact_{leg}" for leg in LEGS)
NOISES = {"no_noise": "nn_", "noise_10p": "n10p_"}
DROPPED = ("tiles",)  # cannot be told from ice (the thesis drops it too)
RATE = 10.0  # [Hz]
COMMIT = "d435310166f6"
DIVERGED = 2.0  # [rad]: a run with a joint angle beyond this has diverged (counted, kept)
SETS = {"clean": "no_noise", "noisy": "noise_10p", "clean_contacts": "contacts/no_noise",
        "noisy_contacts": "contacts/noise_10p"}


class ConvertError(ValueError):
    """A run that is not in the expected format, named with its path and line."""


def git(repo: Path, *args: str, data: bytes | None = None) -> bytes:
    try:
        return subprocess.run(["git", "--git-dir", str(git_dir(repo)), *args], input=data,
                              capture_output=True, check=True).stdout
    except subprocess.CalledProcessError as e:
        raise ConvertError(f"git {' '.join(args[:2])} in {repo}: "
                           f"{e.stderr.decode(errors='replace').strip()}") from None


def git_dir(repo: Path) -> Path:
    """A clone's .git, or the bare repository itself."""
    return repo / ".git" if (repo / ".git").exists() else repo


def runs(repo: Path, commit: str) -> list[tuple[str, str, str, str]]:
    """(noise, ground, job, blob id) of every cleaned run, one per blob, sorted."""
    out, seen = [], set()
    listing = git(repo, "ls-tree", "-r", commit, "data/").decode().splitlines()
    for line in listing:
        info, path = line.split("\t", 1)
        blob = info.split()[2]
        parts = path.split("/")
        if len(parts) != 4 or parts[1] not in NOISES:
            continue
        noise, folder, name = parts[1], parts[2], parts[3]
        stem = name.rsplit(".", 1)[0]
        job = stem.rsplit("_", 1)[-1]
        if not (name.endswith(".txt") and job.startswith("job") and len(job) == 8
                and job[3:].isdigit() and folder.startswith(NOISES[noise])):
            continue
        ground = folder[len(NOISES[noise]):]
        if ground in DROPPED or blob in seen:
            continue
        seen.add(blob)
        out.append((noise, ground, job, blob))
    if not out:
        raise ConvertError(f"{repo} at {commit}: no data/<noise>/<ground>/*_jobNNNNN.txt runs")
    return sorted(out)


def parse_run(text: str, source: str) -> list[list[float]]:
    """Rows of (step, 18 angles, 6 contacts) of one run."""
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        cells = [c for c in line.strip().split(";") if c != ""]
        if not cells:
            continue
        if len(cells) != 1 + len(ANGLES) + len(CONTACTS):
            raise ConvertError(f"{source}, line {n}: {len(cells)} fields, expected "
                               f"{1 + len(ANGLES) + len(CONTACTS)}")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            bad = next(c for c in cells if not _is_float(c))
            raise ConvertError(f"{source}, line {n}: {bad!r} is not a number") from None
    return rows


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def csv_text(rows: list[list[float]], contacts: bool) -> str:
    names = ANGLES + (CONTACTS if contacts else ())
    width = len(names)
    lines = [",".join(("t",) + names)]
    for r in rows:
        lines.append(",".join([repr(round((r[0] - 1) * 0.1, 10))] +
                              [repr(v) for v in r[1:1 + width]]))
    return "\n".join(lines) + "\n"


def read_blobs(repo: Path, blobs: list[str]) -> dict[str, bytes]:
    """The contents of many blobs with one ``git cat-file --batch``."""
    raw = git(repo, "cat-file", "--batch", data=("\n".join(blobs) + "\n").encode())
    out, i = {}, 0
    while i < len(raw):
        end = raw.index(b"\n", i)
        head = raw[i:end].split()
        if len(head) < 3:
            raise ConvertError(f"git cat-file: {raw[i:end].decode(errors='replace')}")
        size = int(head[2])
        out[head[0].decode()] = raw[end + 1:end + 1 + size]
        i = end + 1 + size + 1
    return out


def convert(repo: Path, commit: str, out: Path) -> tuple[dict, dict]:
    """Write every run twice (angles; angles and contacts): the counts per noise and ground,
    and of those the runs that diverged (an angle beyond ``DIVERGED``)."""
    listed = runs(repo, commit)
    blobs = read_blobs(repo, [b for *_, b in listed])
    counts: dict[str, dict[str, int]] = {}
    diverged: dict[str, dict[str, int]] = {}
    for noise, ground, job, blob in listed:
        source = f"{commit}:data/{noise}/{NOISES[noise]}{ground}/..._{job}.txt"
        rows = parse_run(blobs[blob].decode(), source)
        for contacts, root in ((False, out / noise), (True, out / "contacts" / noise)):
            path = root / ground / f"{job}.csv"
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.partial")
            tmp.write_text(csv_text(rows, contacts))
            tmp.replace(path)
        counts.setdefault(noise, {}).setdefault(ground, 0)
        counts[noise][ground] += 1
        far = any(abs(v) > DIVERGED for r in rows for v in r[1:1 + len(ANGLES)])
        diverged.setdefault(noise, {}).setdefault(ground, 0)
        diverged[noise][ground] += far
    return counts, diverged


def crossval(folder: Path, folds: int, extra: list[str]) -> tuple[dict, float]:
    """``rhex-logs crossval FOLDER --folds N`` with its defaults (in this process); its JSON
    and the wall time [s]."""
    from wrappers.logs.cli import main

    tmp = folder.parent / f".{folder.name}.crossval.json"
    start = time.perf_counter()
    code = main(["crossval", str(folder), "--folds", str(folds), "--json", str(tmp), *extra])
    wall = time.perf_counter() - start
    if code:
        raise ConvertError(f"rhex-logs crossval {folder} failed ({code})")
    r = json.loads(tmp.read_text())
    tmp.unlink()
    return r, wall


ABLATIONS = (  # (name, set, crossval keyword arguments, runs per ground or None: all)
    ("0.10.0's learned, one period for all", "clean",
     {"matcher": "learned", "align_channel": 0, "period": "consensus"}, None),
    ("learned, one matcher for every stride", "clean",
     {"matcher": "learned", "n_positions": 0}, None),
    ("auto, one matcher for every stride", "clean", {"n_positions": 0}, None),
    ("auto, the CPG's true period (2.655 s)", "clean", {"period": 2.655}, None),
    ("auto, clean, 99 runs per ground (the noisy set's size)", "clean", {}, 99),
)


def ablations(out: Path, folds: int) -> list[dict]:
    """What each choice of the defaults buys (``ABLATIONS``), in this process."""
    from wrappers.logs import cross_validate, read_labelled_logs

    rows, cache = [], {}
    for name, which, kwargs, per_ground in ABLATIONS:
        if which not in cache:
            cache[which] = read_labelled_logs([out / SETS[which]])
        logs = cache[which]
        if per_ground is not None:
            seen: dict[str, int] = {}
            keep = []
            for log in logs:
                seen[log.label] = seen.get(log.label, 0) + 1
                if seen[log.label] <= per_ground:
                    keep.append(log)
            logs = keep
        start = time.perf_counter()
        r = cross_validate(logs, folds, 0, **kwargs)
        rows.append({"row": name, "set": which, "kwargs": kwargs, "logs": r["logs"],
                     "per_log_accuracy_counting_lost": r["per_log_accuracy_counting_lost"],
                     "per_stride_accuracy_all": r["per_stride_accuracy_all"],
                     "chosen": r["chosen"], "n_positions": r["n_positions"],
                     "period_sources": r["period_sources"],
                     "wall_s": time.perf_counter() - start})
        print(f"ablation {name}: {100 * rows[-1]['per_log_accuracy_counting_lost']:.1f}% of "
              f"{r['logs']} logs right", flush=True)
    return rows


def summarise(r: dict, wall: float) -> dict:
    """What results/kitt10.json keeps of one cross-validation (every key the CLI's JSON has
    but the per-log rows and fold lists)."""
    out = {k: v for k, v in r.items() if k not in ("rows", "fold_logs")}
    out["wall_s"] = wall
    return out


def package_of(module) -> str:
    """``module``'s version and its ``__init__.py`` relative to the folder holding it (a
    results file carries no absolute path of this machine)."""
    path = Path(getattr(module, "__file__", "") or ".")
    return f"{getattr(module, '__version__', '?')}: {path.parent.name}/{path.name}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--repo", type=Path, default=None,
                   help="a clone (or bare mirror) of kitt10/master_thesis_2016 (needed "
                        "unless --skip-convert)")
    p.add_argument("--commit", default=COMMIT, help="the commit that has the data")
    p.add_argument("--out", type=Path, required=True,
                   help="the folder for the converted logs (outside this repository)")
    p.add_argument("--json", type=Path, default=None,
                   help="write the results here (results/kitt10.json); None: print only")
    p.add_argument("--folds", type=int, default=5, help="cross-validation folds, by log")
    p.add_argument("--sets", nargs="+", default=list(SETS), choices=list(SETS),
                   help="which sets to cross-validate")
    p.add_argument("--convert-only", action="store_true", help="convert, run nothing")
    p.add_argument("--skip-convert", action="store_true", help="use the logs already in --out")
    p.add_argument("--baseline", action="store_true",
                   help="also the raw-window baselines (rhex-logs crossval --baseline) on the "
                        "angle-only sets")
    p.add_argument("--beside", nargs="*", default=[],
                   choices=["learned", "logistic", "mlp", "template"],
                   help="also cross-validate these matchers (--matcher M, the other defaults "
                        "kept) on the angle-only sets, reported beside the defaults")
    p.add_argument("--ablations", action="store_true",
                   help="also what each default buys (ABLATIONS: in-process crossval runs)")
    a = p.parse_args(argv)
    counts = diverged = None
    if not a.skip_convert:
        if a.repo is None:
            p.error("--repo is needed to convert (or --skip-convert)")
        try:
            counts, diverged = convert(a.repo, a.commit, a.out)
        except ConvertError as e:
            print(f"kitt10: error: {e}", file=sys.stderr)
            return 2
        for noise, grounds in counts.items():
            print(f"{noise}: {sum(grounds.values())} runs ({sum(diverged[noise].values())} "
                  "diverged), " + ", ".join(f"{g} {n}" for g, n in sorted(grounds.items())))
    if a.convert_only:
        return 0
    import wrappers

    results = {"commit": a.commit, "repo": "kitt10/master_thesis_2016", "runs": counts,
               "diverged_runs": diverged, "diverged_rad": DIVERGED,
               # which classifier ran, without this machine's paths: the package's
               # version and its file inside its own checkout
               "package": package_of(wrappers),
               "protocol": f"rhex-logs crossval DIR --folds {a.folds} (defaults, no --period)"}
    for name in a.sets:
        extra = ["--baseline"] if a.baseline and "contacts" not in name else []
        r, wall = crossval(a.out / SETS[name], a.folds, extra)
        results[name] = summarise(r, wall)
        print(f"{name}: {100 * r['per_log_accuracy_counting_lost']:.1f}% of logs right "
              f"(lost counted wrong), {wall:.1f} s", flush=True)
        for m in a.beside if "contacts" not in name else []:
            r, wall = crossval(a.out / SETS[name], a.folds, ["--matcher", m])
            results[name].setdefault("beside", {})[m] = {
                "per_log_accuracy_counting_lost": r["per_log_accuracy_counting_lost"],
                "per_stride_accuracy_all": r["per_stride_accuracy_all"], "lost": r["lost"],
                "per_ground": {g: v["accuracy_counting_lost"]
                               for g, v in r["per_ground"].items()},
                "n_positions": r["n_positions"], "wall_s": wall}
            print(f"{name}, --matcher {m}: {100 * r['per_log_accuracy_counting_lost']:.1f}% "
                  f"of logs right, {wall:.1f} s", flush=True)
    if a.ablations:
        results["ablations"] = ablations(a.out, a.folds)
    if a.json:
        from rhex_gym.results_io import write_json_atomic

        write_json_atomic(a.json, results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
