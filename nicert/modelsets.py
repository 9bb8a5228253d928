"""Model sets: the members a batch certifies, read from files or named family specs.

A :class:`Member` is one plant with a stable id (plus the parameters it was built from, or
the reason it could not be loaded). Sources:

* a directory of ``.json`` / ``.npz`` / ``.mat`` plant files (one plant each, id = file
  name without suffix) and ``.jsonl`` files (expanded as below), sorted by name;
* a ``.jsonl`` file: one JSON object per line with keys ``A``, ``B``, ``C``, optional ``D``
  and optional ``id`` (default ``f"{stem}-{line:05d}"``);
* an ``.npz`` file with stacked arrays ``A`` of shape ``(N, n, n)``, ``B`` ``(N, n, m)``,
  ``C`` ``(N, m, n)``, optional ``D`` ``(N, m, m)`` and optional ``ids`` ``(N,)``; an
  ``.npz`` with 2-D arrays is a single plant;
* a family spec string (:func:`members_from_spec`): ``random:n=10,count=1000,seed=1``,
  ``non-ni:n=4,count=50,seed=0``, ``mems-tolerance`` (options ``points``, ``stiffness``,
  ``damping``, ``sampling``, ``count``, ``seed``), or a path.

A file that cannot be read, or a record that is not a valid plant, becomes a member with
``plant=None`` and ``error`` set, so a batch reports it as an error row and goes on.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nicert import families
from nicert.errors import FamilySpecError, NicertError, PlantFileError
from nicert.plant import Plant

__all__ = [
    "PLANT_SUFFIXES",
    "Member",
    "as_members",
    "members_from_spec",
    "read_models",
    "write_models",
]

#: File suffixes read as a single plant each.
PLANT_SUFFIXES = (".json", ".npz", ".mat")


@dataclass(frozen=True)
class Member:
    """One plant of a family.

    Attributes
    ----------
    id : str
        Stable, unique id (used to resume a batch).
    plant : Plant or None
        The plant, or ``None`` when it could not be loaded or built.
    params : dict of str to float
        Parameters it was built from (parametric families), else empty.
    error : str
        Why the plant is missing (``""`` when it is present).
    source : str
        Where it came from (a path, a path with a line number, or a spec).
    """

    id: str
    plant: Plant | None
    params: dict[str, float] = field(default_factory=dict)
    error: str = ""
    source: str = ""


def _bad(mid: str, source: str, exc: BaseException | str) -> Member:
    text = exc if isinstance(exc, str) else f"{type(exc).__name__}: {exc}"
    return Member(mid, None, error=text, source=source)


def _read_jsonl(path: Path) -> Iterator[Member]:
    try:
        text = path.read_text()
    except OSError as exc:
        yield _bad(path.stem, str(path), exc)
        return
    lineno = 0
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        default_id = f"{path.stem}-{lineno:05d}"
        src = f"{path}:{lineno}"
        try:
            data = json.loads(line)
        except json.JSONDecodeError as exc:
            yield _bad(default_id, src, f"PlantFileError: line {lineno} is not JSON ({exc})")
            continue
        mid = str(data.get("id", default_id)) if isinstance(data, dict) else default_id
        if not isinstance(data, dict):
            yield _bad(mid, src, "PlantFileError: expected a JSON object with keys A, B, C")
            continue
        try:
            plant = Plant.from_dict(data, name=str(data.get("name", "")) or mid)
        except (NicertError, ValueError, TypeError) as exc:
            yield _bad(mid, src, exc)
            continue
        params = data.get("params") or {}
        yield Member(mid, plant, params={str(k): float(v) for k, v in params.items()},
                     source=src)


def _read_npz(path: Path) -> Iterator[Member]:
    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
    except Exception as exc:  # unreadable archive: one error member
        yield _bad(path.stem, str(path), PlantFileError(f"cannot read {path}: {exc}"))
        return
    A = data.get("A")
    if A is None or A.ndim != 3:
        try:
            yield Member(path.stem, Plant.from_file(path), source=str(path))
        except (NicertError, ValueError) as exc:
            yield _bad(path.stem, str(path), exc)
        return
    count = A.shape[0]
    ids = data.get("ids")
    for i in range(count):
        mid = str(ids[i]) if ids is not None and i < len(ids) else f"{path.stem}-{i:05d}"
        src = f"{path}[{i}]"
        try:
            plant = Plant(A[i], data["B"][i], data["C"][i],
                          data["D"][i] if "D" in data else None,
                          name=mid)
        except (NicertError, ValueError, KeyError, IndexError) as exc:
            yield _bad(mid, src, exc)
            continue
        yield Member(mid, plant, source=src)


def read_models(path: str | Path) -> list[Member]:
    """Read every member from a directory, a ``.jsonl`` file, an ``.npz`` file, or one
    ``.json`` / ``.mat`` plant file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    list of Member
        In file-name order (then line / index order). Unreadable entries are members with
        ``error`` set.

    Raises
    ------
    PlantFileError
        If ``path`` does not exist, or is a directory without any model file.
    """
    p = Path(path)
    if p.is_dir():
        files = sorted(f for f in p.iterdir()
                       if f.is_file() and f.suffix.lower() in (*PLANT_SUFFIXES, ".jsonl"))
        if not files:
            raise PlantFileError(f"directory {str(p)!r} holds no .json/.npz/.mat/.jsonl file")
        out: list[Member] = []
        for f in files:
            out.extend(_read_file(f))
        return out
    if not p.exists():
        raise PlantFileError(f"model file {str(p)!r} does not exist")
    return list(_read_file(p))


def _read_file(p: Path) -> Iterator[Member]:
    suffix = p.suffix.lower()
    if suffix == ".jsonl":
        yield from _read_jsonl(p)
    elif suffix == ".npz":
        yield from _read_npz(p)
    else:
        try:
            yield Member(p.stem, Plant.from_file(p), source=str(p))
        except (NicertError, ValueError) as exc:
            yield _bad(p.stem, str(p), exc)


def write_models(path: str | Path, members: Iterable[Member | tuple[str, Plant]]) -> int:
    """Write plants to one ``.jsonl`` file or one stacked ``.npz`` file.

    Parameters
    ----------
    path : str or Path
        ``.jsonl`` (any sizes) or ``.npz`` (all plants of one size).
    members : iterable of Member or (id, Plant)
        Members without a plant are skipped.

    Returns
    -------
    int
        Number of plants written.

    Raises
    ------
    PlantFileError
        For another suffix, or plants of different sizes in an ``.npz``.
    """
    p = Path(path)
    items: list[tuple[str, Plant, dict[str, float]]] = []
    for m in members:
        if isinstance(m, Member):
            if m.plant is not None:
                items.append((m.id, m.plant, m.params))
        else:
            items.append((m[0], m[1], {}))
    suffix = p.suffix.lower()
    if suffix == ".jsonl":
        with p.open("w") as fh:
            for mid, plant, params in items:
                rec: dict[str, Any] = {"id": mid, **plant.to_dict()}
                if params:
                    rec["params"] = params
                fh.write(json.dumps(rec) + "\n")
    elif suffix == ".npz":
        shapes = {(pl.n_states, pl.n_io) for _, pl, _ in items}
        if len(shapes) > 1:
            raise PlantFileError(f"an .npz model set needs plants of one size, got {shapes}")
        np.savez(p, A=np.stack([pl.A for _, pl, _ in items]),
                 B=np.stack([pl.B for _, pl, _ in items]),
                 C=np.stack([pl.C for _, pl, _ in items]),
                 D=np.stack([pl.D for _, pl, _ in items]),
                 ids=np.array([mid for mid, _, _ in items]))
    else:
        raise PlantFileError(f"model set {str(p)!r}: use a .jsonl or .npz file")
    return len(items)


def as_members(items: Iterable[Any]) -> list[Member]:
    """Normalize a family to a list of :class:`Member`.

    Parameters
    ----------
    items : iterable
        Of :class:`Member`, :class:`Plant` (id ``f"member-{i:05d}"``, or the plant's name when
        all names are distinct), ``(id, Plant)`` / ``(id, Plant, ...)`` tuples (as yielded by
        :func:`nicert.families.ni_family` and :func:`~nicert.families.non_ni_family`), or
        :class:`nicert.families.ParametricMember`.

    Returns
    -------
    list of Member

    Raises
    ------
    FamilySpecError
        If an item has an unknown type or two members share an id.
    """
    raw = list(items)
    plants_only = all(isinstance(x, Plant) for x in raw)
    names = [x.name for x in raw] if plants_only else []
    use_names = plants_only and all(names) and len(set(names)) == len(names)
    out: list[Member] = []
    for i, x in enumerate(raw):
        if isinstance(x, Member):
            out.append(x)
        elif isinstance(x, Plant):
            out.append(Member(x.name if use_names else f"member-{i:05d}", x))
        elif isinstance(x, families.ParametricMember):
            out.append(Member(x.id, x.plant, params=dict(x.params), error=x.error))
        elif isinstance(x, tuple) and len(x) >= 2 and isinstance(x[1], Plant | None):
            out.append(Member(str(x[0]), x[1]))
        else:
            raise FamilySpecError(f"family item {i}: expected a Plant, Member or (id, Plant), "
                                  f"got {type(x).__name__}")
    seen: set[str] = set()
    for m in out:
        if m.id in seen:
            raise FamilySpecError(f"member id {m.id!r} occurs more than once")
        seen.add(m.id)
    return out


# ------------------------------------------------------------------- spec strings
def _parse_options(text: str) -> dict[str, str]:
    opts: dict[str, str] = {}
    if not text:
        return opts
    for part in text.split(","):
        if not part.strip():
            continue
        if "=" not in part:
            raise FamilySpecError(f"family option {part!r}: expected key=value")
        k, v = part.split("=", 1)
        opts[k.strip()] = v.strip()
    return opts


def _take(opts: dict[str, str], key: str, kind: type, default: Any) -> Any:
    if key not in opts:
        return default
    raw = opts.pop(key)
    try:
        if kind is bool:
            if raw.lower() in ("1", "true", "yes", "on"):
                return True
            if raw.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError(raw)
        if kind is tuple:
            lo, hi = raw.split(":")
            return (float(lo), float(hi))
        if kind is float and raw.lower() == "none":
            return None
        return kind(raw)
    except ValueError:
        raise FamilySpecError(f"family option {key}={raw!r}: expected {kind.__name__}") from None


def _no_leftovers(name: str, opts: dict[str, str], allowed: Sequence[str]) -> None:
    if opts:
        raise FamilySpecError(f"family {name!r}: unknown option(s) {sorted(opts)}; "
                              f"known: {', '.join(allowed)}")


_RANDOM_KEYS = ("n", "m", "count", "seed", "damping", "decades", "omega0", "lag_fraction",
                "feedthrough", "condition", "lossless", "structure", "residue_rank",
                "badly_scaled")


def members_from_spec(spec: str) -> list[Member]:
    """The members named by a spec string (a built-in family or a path).

    Parameters
    ----------
    spec : str
        ``random:KEY=VALUE,...`` with keys ``n`` (required), ``count`` (required), ``seed``
        (default 0), ``m``, ``damping`` (``lo:hi``), ``decades``, ``omega0``,
        ``lag_fraction``, ``feedthrough``, ``condition`` (a number or ``none``),
        ``lossless``, ``structure``, ``residue_rank``, ``badly_scaled`` (see
        :func:`nicert.families.random_ni_plant`); ``non-ni:n=..,count=..,seed=..,m=..``;
        ``mems-tolerance[:points=5,stiffness=0.1,damping=0.5,sampling=grid,count=..,seed=..]``;
        otherwise a path for :func:`read_models`.

    Returns
    -------
    list of Member

    Raises
    ------
    FamilySpecError
        For an unknown family or option.
    PlantFileError
        For a path that does not exist.
    """
    head, _, rest = spec.partition(":")
    name = head.strip().lower()
    if name == "random":
        opts = _parse_options(rest)
        try:
            n = int(opts.pop("n"))
            count = int(opts.pop("count"))
        except KeyError as exc:
            raise FamilySpecError(f"family 'random': option {exc.args[0]!r} is required "
                                  "(e.g. random:n=10,count=1000,seed=1)") from None
        except ValueError as exc:
            raise FamilySpecError(f"family 'random': {exc}") from None
        kw: dict[str, Any] = {
            "seed": _take(opts, "seed", int, 0), "m": _take(opts, "m", int, 1),
            "damping": _take(opts, "damping", tuple, (1e-3, 1e-1)),
            "decades": _take(opts, "decades", float, 2.0),
            "omega0": _take(opts, "omega0", float, 1.0),
            "lag_fraction": _take(opts, "lag_fraction", float, 0.0),
            "feedthrough": _take(opts, "feedthrough", bool, False),
            "condition": _take(opts, "condition", float, 1e2),
            "lossless": _take(opts, "lossless", int, 0),
            "structure": _take(opts, "structure", str, "modal"),
            "residue_rank": _take(opts, "residue_rank", int, 1),
            "badly_scaled": _take(opts, "badly_scaled", bool, False),
        }
        _no_leftovers("random", opts, _RANDOM_KEYS)
        return [Member(mid, p, source=spec) for mid, p in families.ni_family(count, n, **kw)]
    if name in ("non-ni", "non_ni"):
        opts = _parse_options(rest)
        try:
            n = int(opts.pop("n"))
            count = int(opts.pop("count"))
        except KeyError as exc:
            raise FamilySpecError(f"family 'non-ni': option {exc.args[0]!r} is required") \
                from None
        seed = _take(opts, "seed", int, 0)
        m = _take(opts, "m", int, 1)
        reason = _take(opts, "reason", str, None)
        _no_leftovers("non-ni", opts, ("n", "count", "seed", "m", "reason"))
        fam = families.non_ni_family(count, n, m, seed=seed,
                                     reasons=None if reason is None else [reason])
        return [Member(mid, p, source=spec) for mid, p, _ in fam]
    if name in ("mems-tolerance", "mems_tolerance"):
        opts = _parse_options(rest)
        kw = {"points": _take(opts, "points", int, 5),
              "stiffness": _take(opts, "stiffness", float, 0.10),
              "damping": _take(opts, "damping", float, 0.50),
              "sampling": _take(opts, "sampling", str, "grid"),
              "count": _take(opts, "count", int, 100),
              "seed": _take(opts, "seed", int, 0)}
        _no_leftovers("mems-tolerance", opts,
                      ("points", "stiffness", "damping", "sampling", "count", "seed"))
        return [Member(x.id, x.plant, params=dict(x.params), error=x.error, source=spec)
                for x in families.mems_tolerance_family(**kw)]
    if Path(spec).exists():
        return read_models(spec)
    if rest and not Path(spec).exists() and name.isidentifier():
        raise FamilySpecError(f"unknown family {head!r} (built in: random, non-ni, "
                              "mems-tolerance; or give a file or directory)")
    return read_models(spec)
