"""The on-disk trial format: one CSV file per trial plus a ``manifest.json`` with labels.

Layout of a trial folder::

    <folder>/manifest.json
    <folder>/trials/<trial id>.csv

Each CSV has a header row and one row per motion-capture frame. Columns::

    t                         seconds (capture time, monotonically non-decreasing)
    hand_0 .. hand_{D-1}      hand (wrist) position, metres; ``nan`` where the marker was not visible
    <object>_0 .. _{D-1}      centre of each object named in the manifest, metres (constant or per frame)

``manifest.json``::

    {"format": "dmp_recognition.trials", "version": 1, "dim": 3, "units": "m",
     "rate_hz": 30.0, "objects": ["LO", "RO"], "behaviours": ["R", "D", "L"],
     "description": "...", "generator": {...parameters and seed, if generated...},
     "trials": [{"id": "R_LO_000", "file": "trials/R_LO_000.csv", "behaviour": "R",
                 "object": "LO", "split": "train", "meta": {...}}, ...]}

``split`` is ``"train"``, ``"test"`` or ``null``; :func:`paper_split` makes the paper's 60/40 split.
"""

from __future__ import annotations

import datetime
import json
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import ConfigDict, Field

from dmp_recognition import schema

FORMAT_NAME = "dmp_recognition.trials"
FORMAT_VERSION = 1


class TrialFormatError(ValueError):
    """A trial folder, manifest or CSV file does not follow the documented format."""


@dataclass
class Trial:
    """One recorded or generated motion.

    Parameters
    ----------
    t : array, shape (T,)
        Capture times in seconds, non-decreasing.
    hand : array, shape (T, D)
        Hand positions in metres; rows of NaN mark frames where the hand marker was not visible.
    objects : dict of str to array, shape (D,) or (T, D)
        Object centres in metres, by object name.
    behaviour : str or None
        Label of the behaviour (e.g. ``"R"``), None when unlabelled.
    object : str or None
        Name of the object acted upon (a key of ``objects``), None when unlabelled.
    trial_id : str
        Unique name of the trial inside its set; also the CSV file stem.
    split : str or None
        ``"train"``, ``"test"`` or None.
    meta : dict
        Free JSON-serialisable metadata (generator parameters of this trial, source log, ...).
    """

    t: np.ndarray
    hand: np.ndarray
    objects: dict
    behaviour: str | None = None
    object: str | None = None
    trial_id: str = "trial"
    split: str | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        self.hand = np.asarray(self.hand, dtype=float)
        if self.t.ndim != 1:
            raise TrialFormatError(f"trial {self.trial_id}: t must be 1-D, got shape {self.t.shape}")
        if self.hand.ndim != 2 or self.hand.shape[0] != self.t.shape[0]:
            raise TrialFormatError(
                f"trial {self.trial_id}: hand must have shape (T, D) with T={self.t.shape[0]}, got {self.hand.shape}"
            )
        if not np.all(np.isfinite(self.t)):
            raise TrialFormatError(f"trial {self.trial_id}: t contains non-finite values")
        if self.t.size > 1 and np.any(np.diff(self.t) < 0):
            raise TrialFormatError(f"trial {self.trial_id}: t is not monotonically non-decreasing")
        objs = {}
        for name, pos in dict(self.objects).items():
            p = np.asarray(pos, dtype=float)
            if p.shape not in ((self.dim,), (self.t.shape[0], self.dim)):
                raise TrialFormatError(
                    f"trial {self.trial_id}: object {name!r} must have shape ({self.dim},) or "
                    f"({self.t.shape[0]}, {self.dim}), got {p.shape}"
                )
            objs[str(name)] = p
        self.objects = objs
        if self.object is not None and self.object not in self.objects:
            raise TrialFormatError(
                f"trial {self.trial_id}: labelled object {self.object!r} is not among {sorted(self.objects)}"
            )

    @property
    def dim(self) -> int:
        """Spatial dimension D."""
        return int(self.hand.shape[1])

    @property
    def label(self) -> tuple[str | None, str | None]:
        """(behaviour, object) pair."""
        return (self.behaviour, self.object)

    def object_position(self, name: str, frame: int = 0) -> np.ndarray:
        """Centre of object ``name`` at ``frame`` (metres, shape (D,))."""
        p = self.objects[name]
        return p if p.ndim == 1 else p[frame]


@dataclass
class TrialSet:
    """Trials plus the set-level metadata of a manifest."""

    trials: list
    objects: list
    behaviours: list
    rate_hz: float = 30.0
    dim: int = 3
    units: str = "m"
    description: str = ""
    generator: dict = field(default_factory=dict)

    def split(self, name: str) -> list:
        """Trials whose split is ``name`` (``"train"`` or ``"test"``)."""
        return [tr for tr in self.trials if tr.split == name]

    @property
    def train(self) -> list:
        """Training trials."""
        return self.split("train")

    @property
    def test(self) -> list:
        """Test trials."""
        return self.split("test")

    @property
    def classes(self) -> list:
        """All (behaviour, object) pairs in behaviour-major order."""
        return [(b, o) for b in self.behaviours for o in self.objects]


def paper_split(trials: Sequence[Trial], train_fraction: float = 0.6, seed: int = 0) -> None:
    """Assign ``split`` in place: per (behaviour, object) class, ``train_fraction`` of trials to train.

    The split is stratified and reproducible (``seed``); the paper uses 60 % training, 40 % testing.
    """
    rng = np.random.default_rng(seed)
    by_class: dict = {}
    for tr in trials:
        by_class.setdefault(tr.label, []).append(tr)
    for key in sorted(by_class, key=lambda k: (str(k[0]), str(k[1]))):
        group = by_class[key]
        order = rng.permutation(len(group))
        n_train = int(round(train_fraction * len(group)))
        for rank, idx in enumerate(order):
            group[idx].split = "train" if rank < n_train else "test"


def _columns(dim: int, object_names: Iterable[str]) -> list:
    cols = ["t"] + [f"hand_{k}" for k in range(dim)]
    for name in object_names:
        cols += [f"{name}_{k}" for k in range(dim)]
    return cols


def write_trial_csv(path: str | os.PathLike, trial: Trial, object_names: Sequence[str]) -> None:
    """Write one trial as CSV (see module docstring for the columns)."""
    T = trial.t.shape[0]
    blocks = [trial.t[:, None], trial.hand]
    for name in object_names:
        p = trial.objects[name]
        blocks.append(np.broadcast_to(p, (T, trial.dim)))
    data = np.hstack(blocks)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, data, delimiter=",", header=",".join(_columns(trial.dim, object_names)), comments="", fmt="%.9g")


def read_trial_csv(path: str | os.PathLike, dim: int, object_names: Sequence[str], **labels) -> Trial:
    """Read one trial CSV written by :func:`write_trial_csv`; ``labels`` go to :class:`Trial`."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as fh:
            header = fh.readline().strip().split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise TrialFormatError(f"cannot read trial file {path}: {exc}") from exc
    expected = _columns(dim, object_names)
    if header != expected:
        raise TrialFormatError(f"{path}: columns {header} do not match the manifest ({expected})")
    if data.shape[1] != len(expected):
        raise TrialFormatError(f"{path}: {data.shape[1]} columns, expected {len(expected)}")
    objects = {}
    for i, name in enumerate(object_names):
        block = data[:, 1 + dim * (i + 1) : 1 + dim * (i + 2)]
        objects[name] = block[0].copy() if np.allclose(block, block[:1], equal_nan=True) else block
    return Trial(t=data[:, 0], hand=data[:, 1 : 1 + dim], objects=objects, **labels)


def write_trials(folder: str | os.PathLike, trial_set: TrialSet) -> Path:
    """Write ``trial_set`` to ``folder`` (manifest + one CSV per trial); returns the manifest path."""
    folder = Path(folder)
    (folder / "trials").mkdir(parents=True, exist_ok=True)
    ids = [tr.trial_id for tr in trial_set.trials]
    if len(set(ids)) != len(ids):
        raise TrialFormatError("trial ids must be unique within a set")
    entries = []
    for tr in trial_set.trials:
        rel = f"trials/{tr.trial_id}.csv"
        write_trial_csv(folder / rel, tr, trial_set.objects)
        entries.append(
            {
                "id": tr.trial_id,
                "file": rel,
                "behaviour": tr.behaviour,
                "object": tr.object,
                "split": tr.split,
                "meta": tr.meta,
            }
        )
    manifest = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "dim": trial_set.dim,
        "units": trial_set.units,
        "rate_hz": trial_set.rate_hz,
        "objects": list(trial_set.objects),
        "behaviours": list(trial_set.behaviours),
        "description": trial_set.description,
        "generator": trial_set.generator,
        "trials": entries,
    }
    path = folder / "manifest.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(manifest, indent=1, default=_json_default), encoding="utf-8")
    os.replace(tmp, path)
    return path


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


Label = Annotated[str, Field(min_length=1)]


@dataclass
class _Entry:
    """One ``trials`` entry of a manifest (keys other readers add are ignored)."""

    __pydantic_config__ = ConfigDict(extra="ignore", allow_inf_nan=False)

    id: Label
    file: Label
    behaviour: str | None = None
    object: str | None = None
    split: str | None = None
    meta: dict | None = None


@dataclass
class _Manifest:
    """What ``manifest.json`` must hold, with types and ranges (keys other readers add are ignored)."""

    __pydantic_config__ = ConfigDict(extra="ignore", allow_inf_nan=False)

    format: str
    version: int
    dim: Annotated[int, Field(ge=1, le=64)]
    objects: list[Label]
    behaviours: list[Label]
    trials: list[_Entry]
    rate_hz: Annotated[float, Field(gt=0, le=1e6)] = 30.0
    units: str = "m"
    description: str | None = ""
    generator: dict | None = field(default_factory=dict)


def read_manifest(folder: str | os.PathLike) -> dict:
    """Read and validate ``folder/manifest.json`` (types and ranges of every key, trial files inside ``folder``).

    Raises
    ------
    TrialFormatError
        One line naming the manifest and the key (e.g. ``trials: Input should be a valid list``); a trial file
        outside the folder (``../``, an absolute path, a symbolic link out) is refused without being read.
    """
    folder = Path(folder)
    path = folder / "manifest.json"
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise TrialFormatError(f"no trial manifest at {path}") from exc
    except RecursionError:
        raise TrialFormatError(f"cannot parse trial manifest {path}: nested too deeply") from None
    except (OSError, ValueError) as exc:
        raise TrialFormatError(f"cannot parse trial manifest {path}: {exc}") from exc
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT_NAME:
        raise TrialFormatError(f"{path} is not a {FORMAT_NAME} manifest")
    if manifest.get("version") != FORMAT_VERSION:
        raise TrialFormatError(f"{path}: unsupported trial format version {manifest.get('version')}")
    for key in ("dim", "objects", "behaviours", "trials"):
        if key not in manifest:
            raise TrialFormatError(f"{path}: missing key {key!r}")
    try:
        checked = schema.validate(_Manifest, manifest)
    except schema.ConfigError as exc:
        raise TrialFormatError(f"{path}: {exc}") from None
    except RecursionError:
        raise TrialFormatError(f"{path}: nested too deeply") from None
    ids = [e.id for e in checked.trials]
    if len(set(ids)) != len(ids):
        raise TrialFormatError(f"{path}: trials: a trial id appears twice")
    for i, e in enumerate(checked.trials):
        trial_file(folder, e.file, f"{path}: trials.{i}.file")
    return manifest


def trial_file(folder: str | os.PathLike, relative: str, where: str = "trial file") -> Path:
    """The path of a manifest's trial file, which must lie inside ``folder`` (checked before anything is read)."""
    base = Path(folder).resolve()
    rel = Path(relative)
    if rel.is_absolute():
        raise TrialFormatError(f"{where}: must be a path relative to the trial folder")
    target = (base / rel).resolve()
    if target != base and base not in target.parents:
        raise TrialFormatError(f"{where}: points outside the trial folder (trial files must stay inside it)")
    return target


def read_trials(folder: str | os.PathLike, split: str | None = None) -> TrialSet:
    """Read a trial folder; with ``split`` keep only the trials of that split."""
    folder = Path(folder)
    m = schema.validate(_Manifest, read_manifest(folder))
    trials = []
    for entry in m.trials:
        if split is not None and entry.split != split:
            continue
        trials.append(
            read_trial_csv(
                trial_file(folder, entry.file),
                m.dim,
                m.objects,
                behaviour=entry.behaviour,
                object=entry.object,
                trial_id=entry.id,
                split=entry.split,
                meta=entry.meta or {},
            )
        )
    return TrialSet(
        trials=trials,
        objects=list(m.objects),
        behaviours=list(m.behaviours),
        rate_hz=float(m.rate_hz),
        dim=m.dim,
        units=m.units,
        description=m.description or "",
        generator=m.generator or {},
    )


def backup_name(path: str | os.PathLike, now: datetime.datetime | None = None) -> Path:
    """``NAME.bak-<UTC time>`` next to ``path`` (e.g. ``reaching.bak-20261218T004201Z``), not yet existing."""
    p = Path(path)
    now = now or datetime.datetime.now(datetime.UTC)
    stem = f"{p.name}.bak-{now.strftime('%Y%m%dT%H%M%SZ')}"
    candidate, k = p.with_name(stem), 1
    while candidate.exists():
        candidate, k = p.with_name(f"{stem}-{k}"), k + 1
    return candidate
