"""Record and compare ``prepare`` / modal-route results on a fixed corpus of plants.

Used before and after a change of :mod:`nicert.ni.lemma.routes` (the stacked ``prepare``
and ``modal`` candidate): ``record OUT.pkl`` stores, for every plant of the corpus, the
poles, ``b``, the modal form (its arrays, blocks, conditioning and minimality decision), the
reason, and the first ``modal`` candidate of the plant; ``compare OUT.pkl`` recomputes them
(per plant and, when :func:`prepare_many` exists, in shuffled stacks) and reports every
difference: decisions (minimality, whether a modal form or candidate exists) must be
identical, arrays are compared bit for bit and by their largest relative difference.

The corpus: the stored test plants (``tests/data/*.npz``), random NI plants (SISO and MIMO,
``n = 2 .. 40``, coordinates of condition 1e2 and 1e4, lags, feedthrough, lossless modes),
spring-mass chains, lightly damped (``zeta`` 1e-4 .. 1e-3) and badly scaled plants.
Run ``python benchmarks/modal_stack_corpus.py record /tmp/before.pkl`` on the old code and
``... compare /tmp/before.pkl`` on the new one.
"""

from __future__ import annotations

import argparse
import pickle
import sys
from pathlib import Path
from typing import Any

import numpy as np

from nicert.errors import FamilySpecError
from nicert.models.families import random_ni_plant
from nicert.models.plant import Plant
from nicert.ni.lemma import routes

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def corpus() -> list[tuple[str, Plant]]:
    """The named plants (deterministic on one machine and BLAS)."""
    import chains
    import stored

    out: list[tuple[str, Plant]] = []
    for f in sorted((ROOT / "tests" / "data").glob("*.npz")):
        for case, arr in stored.arrays(f.stem).items():
            for sfx in ("", "_a", "_b"):
                if "A" + sfx not in arr or "B" + sfx not in arr:
                    continue
                m = arr["B" + sfx].shape[1]
                D = arr.get("D" + sfx, np.zeros((m, m)))
                out.append((f"stored:{f.stem}:{case}{sfx}",
                            Plant(arr["A" + sfx], arr["B" + sfx], arr["C" + sfx], D)))
    for m in (1, 2, 3):
        for n in range(max(2, m), 41):
            for seed in range(3):
                for cond in (1e2, 1e4):
                    kw: dict[str, Any] = {"condition": cond}
                    if seed == 1:
                        kw["lag_fraction"] = 0.3
                    if seed == 2:
                        kw["feedthrough"] = True
                    try:
                        p = random_ni_plant(n, m, rng=10_000 * m + 100 * n + seed, **kw)
                    except FamilySpecError as exc:
                        print(f"skip random n={n} m={m}: {exc}")
                        continue
                    out.append((f"random:n{n}:m{m}:s{seed}:c{cond:g}", p))  # type: ignore
    for n in (4, 8, 12, 20, 30, 40):
        for m in (1, 2):
            out.append((f"lossless:n{n}:m{m}", random_ni_plant(  # type: ignore[arg-type]
                n, m, rng=7 * n + m, lossless=1 if m == 1 else 2)))
            out.append((f"light:n{n}:m{m}", random_ni_plant(  # type: ignore[arg-type]
                n, m, rng=11 * n + m, damping=(1e-4, 1e-3))))
            out.append((f"badscale:n{n}:m{m}", random_ni_plant(  # type: ignore[arg-type]
                n, m, rng=13 * n + m, badly_scaled=True, decades=6.0)))
            out.append((f"rank2:n{n}:m{m}", random_ni_plant(  # type: ignore[arg-type]
                n, 2, rng=17 * n + m, residue_rank=2))) if n % 4 == 0 else None
            out.append((f"mech:n{n}:m{m}", random_ni_plant(  # type: ignore[arg-type]
                n, m, rng=19 * n + m, structure="mechanical", condition=None)))
    for N in (2, 5, 10, 20):
        for ends in ("grounded", "free"):
            for damping in ("none", "proportional", "random", "negative"):
                out.append((f"chain:{N}:{ends}:{damping}",
                            chains.chain(N, ends=ends, damping=damping, seed=N)))
        out.append((f"chain:{N}:mimo", chains.chain(N, damping="random", seed=N, inputs=2)))
        out.append((f"chain:{N}:noncolloc", chains.chain(N, damping="random", seed=N,
                                                         sensor_shift=1)))
    return out


def _modal_Y(prep: routes.Prepared) -> tuple[Any, str]:
    (c,) = routes.candidates(prep, routes=("modal",))
    return c.Y, c.reason


def record_one(prep: routes.Prepared, cand: tuple[Any, str]) -> dict[str, Any]:
    """The fields compared."""
    mf = prep.modal
    rec: dict[str, Any] = {"poles": prep.poles, "b": prep.b, "reason": prep.modal_reason,
                           "Y": cand[0], "Y_reason": cand[1], "modal": None}
    if mf is not None:
        rec["modal"] = {"T": mf.T, "Am": mf.Am, "Bm": mf.Bm, "Cm": mf.Cm, "blocks": mf.blocks,
                        "n_lossless": mf.n_lossless, "cond": mf.cond,
                        "eigenvalues": mf.eigenvalues, "minimal": mf.minimal}
    return rec


def record(path: Path) -> None:
    """Store today's per-plant results."""
    data = {}
    for name, p in corpus():
        prep = routes.prepare(p)
        data[name] = record_one(prep, _modal_Y(prep))
    with open(path, "wb") as fh:
        pickle.dump(data, fh)
    n_modal = sum(r["modal"] is not None for r in data.values())
    n_y = sum(r["Y"] is not None for r in data.values())
    print(f"recorded {len(data)} plants ({n_modal} with a modal form, {n_y} modal candidates)"
          f" -> {path}")


def _rel(a: Any, b: Any) -> float:
    a, b = np.asarray(a), np.asarray(b)
    d = float(np.max(np.abs(a - b))) if a.size else 0.0
    s = float(np.max(np.abs(b))) if b.size else 0.0
    return d / s if s > 0 else d


def diff(old: dict[str, Any], new: dict[str, Any]) -> tuple[list[str], dict[str, float]]:
    """Decision differences (must be none) and the largest relative array difference."""
    bad: list[str] = []
    rel: dict[str, float] = {}

    def arr(key: str, a: Any, b: Any) -> None:
        if (a is None) != (b is None):
            bad.append(f"{key}: None vs not None")
            return
        if a is None:
            return
        if np.shape(a) != np.shape(b):
            bad.append(f"{key}: shape {np.shape(a)} vs {np.shape(b)}")
            return
        if not np.array_equal(a, b, equal_nan=True):
            rel[key] = _rel(a, b)

    arr("poles", old["poles"], new["poles"])
    arr("b", old["b"], new["b"])
    if old["reason"] != new["reason"]:
        bad.append(f"reason: {old['reason']!r} vs {new['reason']!r}")
    if (old["modal"] is None) != (new["modal"] is None):
        bad.append("modal form exists vs not")
    elif old["modal"] is not None:
        mo, mn = old["modal"], new["modal"]
        for k in ("blocks", "n_lossless", "minimal"):
            if mo[k] != mn[k]:
                bad.append(f"modal.{k}: {mo[k]!r} vs {mn[k]!r}")
        for k in ("T", "Am", "Bm", "Cm", "eigenvalues"):
            arr(f"modal.{k}", mo[k], mn[k])
        if mo["cond"] != mn["cond"]:
            rel["modal.cond"] = abs(mo["cond"] - mn["cond"]) / mo["cond"]
    if (old["Y"] is None) != (new["Y"] is None):
        bad.append(f"candidate exists vs not: {old['Y_reason']!r} vs {new['Y_reason']!r}")
    else:
        arr("Y", old["Y"], new["Y"])
        if old["Y"] is None and old["Y_reason"] != new["Y_reason"]:
            rel["Y_reason"] = 1.0
            print(f"   reason changed: {old['Y_reason']!r} -> {new['Y_reason']!r}")
    return bad, rel


def compare(path: Path) -> int:
    """Recompute and report the differences; exit code 1 on a decision difference."""
    with open(path, "rb") as fh:
        old = pickle.load(fh)
    items = corpus()
    news: dict[str, dict[str, dict[str, Any]]] = {"per-plant": {}}
    for name, p in items:
        prep = routes.prepare(p)
        news["per-plant"][name] = record_one(prep, _modal_Y(prep))
    many = getattr(routes, "prepare_many", None)
    cands = getattr(routes, "modal_candidates_many", None)
    if many is not None and cands is not None:
        fresh = corpus()  # new plant objects: empty memos
        order = np.random.default_rng(5).permutation(len(fresh))
        shuffled = [fresh[i] for i in order]
        plants = [p for _, p in shuffled]
        preps = many(plants)
        cs = cands(plants)
        news["stacked"] = {name: record_one(pr, (c.Y, c.reason))
                           for (name, _), pr, c in zip(shuffled, preps, cs, strict=True)}
    code = 0
    for label, new in news.items():
        n_bad, worst, n_diff = 0, {}, 0
        for name in old:
            bad, rel = diff(old[name], new[name])
            if bad:
                n_bad += 1
                print(f"DECISION {label} {name}: {bad}")
            if rel:
                n_diff += 1
            for k, v in rel.items():
                if v > worst.get(k, (-1.0, ""))[0]:
                    worst[k] = (v, name)
        print(f"{label}: {len(old)} plants, {n_bad} decision differences, {n_diff} with "
              "array differences")
        for k, (v, name) in sorted(worst.items()):
            print(f"   largest relative difference of {k}: {v:.3g} ({name})")
        code = code or int(n_bad > 0)
    return code


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("record", "compare"))
    ap.add_argument("path", type=Path)
    args = ap.parse_args()
    if args.mode == "record":
        record(args.path)
        return 0
    return compare(args.path)


if __name__ == "__main__":
    sys.exit(main())
