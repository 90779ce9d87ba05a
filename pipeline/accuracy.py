"""The accuracy controller (``targets`` and ``budget`` of a sweep): run, merge, refit; while a
scene's target standard error is not met and the budget allows, add realisations where they are
needed and run again, reusing every finished block.  It knows the run only as ``run_once(plan)``
(:func:`accuracy_rounds`) or as :func:`pipeline.run.run_plan` (:func:`run_to_targets`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from .model.records import BLOCK
from .plan import Plan, plan_sweep
from .run import RunOptions, SweepResult, run_plan, sweep_lock
from .spec import SweepSource
from .store import read_dataset, write_netcdf


def growth_factor(ratio: float) -> float:
    """How many times the realisations of a size should grow when its worst target quantity has
    ``ratio`` = achieved / target standard error: 1 where met; else the ``R^(-1/2)`` law with a
    20 % margin, ``1.2 ratio^2``, kept between 1.25x and 4x (2x where the error is not finite)."""
    if ratio <= 1.0:
        return 1.0
    if not math.isfinite(ratio):
        return 2.0
    return min(4.0, max(1.25, 1.2 * min(ratio, 2.0) ** 2))  # capped before squaring: a target of 1e-300 overflowed


def size_factors(by_size: dict, targets: dict[str, dict[str, float]], sizes) -> dict[int, float]:
    """``{L: growth factor}`` from :func:`~pipeline.analysis.scenes.achieved_errors_by_size`: each
    size grows by its own rows' worst ratio to their targets (a P(v) tail met at L = 50 adds
    nothing there while L = 400 grows); rows over several sizes (``L`` None: a fit of zeta, a
    collapse) make every size grow by theirs."""
    worst: dict[int | None, float] = {}
    for scene, keys in targets.items():
        for key, target in keys.items():
            for L, err in by_size[scene][key].items():
                worst[L] = max(worst.get(L, 0.0), err / target)
    shared = growth_factor(worst.get(None, 0.0))
    return {L: max(shared, growth_factor(worst.get(L, 0.0))) for L in sizes}


def within_budget(factors: dict[int, float], realisations: dict[int, int], cost: dict[int, float], spent: float,
                  limit: float) -> tuple[dict[int, float], bool]:
    """``factors`` cut so that the next round's total is expected within ``limit``: the total
    scales as ``sum_L cost_L R_L f_L / sum_L cost_L R_L`` from ``spent`` (``cost``: per realisation
    of size L, in the budget's unit); every ``f_L`` becomes ``f_L^c`` with the largest ``c`` in
    [0, 1] that fits (one common ``c``: the sizes keep their order of need).  Returns the factors and
    whether they were cut."""
    now = sum(cost.get(L, 0.0) * R for L, R in realisations.items())
    if now <= 0.0:
        return factors, False

    def total(c):
        return spent * sum(cost.get(L, 0.0) * R * factors[L] ** c for L, R in realisations.items()) / now

    if total(1.0) <= limit:
        return factors, False
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if total(mid) <= limit else (lo, mid)
    return {L: f**lo for L, f in factors.items()}, True


def grown_realisations(R, factors: dict[int, float], capped: bool):
    """The realisations of each size times its factor in whole blocks of the kernel: rounded up, or
    down when a budget cut the factors (then possibly unchanged: nothing more fits); a size whose
    factor is 1 keeps its count.  An int stays an int while every size grows alike."""
    def scale(r, f):
        if f <= 1.0:
            return r
        x = r * f / BLOCK
        return max(r, int(math.floor(x)) * BLOCK) if capped else max(r + BLOCK, int(math.ceil(x)) * BLOCK)
    by_L = {L: scale(R[L] if isinstance(R, dict) else R, f) for L, f in factors.items()}
    if not isinstance(R, dict) and len(set(by_L.values())) == 1:
        return next(iter(by_L.values()))
    return by_L


def cost_per_realisation(plan: Plan, unit: str) -> dict[int, float]:
    """What one more realisation of each size costs, summed over its Monte Carlo points, in the
    budget's ``unit`` (``cpu_seconds``: the planner's cost model; ``site_updates``: exact)."""
    from .plan import seconds_per_realisation

    cost: dict[int, float] = {}
    for pp in plan.points:
        if pp.mc_scenes and pp.realisations:
            c = (pp.site_updates / pp.realisations if unit == "site_updates"
                 else seconds_per_realisation(pp, plan.sweep.precision))
            cost[pp.point.L] = cost.get(pp.point.L, 0.0) + c
    return cost


def run_to_targets(plan: Plan, out_dir: Path, source: SweepSource, options: RunOptions = RunOptions()
                   ) -> SweepResult:
    """An accuracy-driven sweep: run, merge, refit; while a scene's target standard error is not
    met and the budget allows, add realisations and run again (the finished blocks are reused).

    Each size L grows by its own rows: the ``R^(-1/2)`` law of its worst unmet target (times 1.2,
    between 1.25x and 4x; :func:`size_factors`), rows over several sizes (a fit of zeta) growing
    every size; a size whose rows meet their targets keeps its realisations.  The growth is cut
    to what the budget leaves (:func:`within_budget`: each size's cost per realisation from the
    planner's cost model, or exact for a budget in site-updates).
    The rounds, achieved errors and the outcome (``targets met`` or ``budget exhausted``) are
    stored in the dataset's ``accuracy`` attribute and shown by the report.
    """
    sweep = plan.sweep
    lock = sweep_lock(Path(out_dir) / sweep.name)
    try:
        return _rounds(plan, out_dir, source, options)
    finally:
        lock.release()


def _rounds(plan: Plan, out_dir: Path, source: SweepSource, options: RunOptions) -> SweepResult:
    def run_once(plan):
        res = run_plan(plan, out_dir, source, options, locked=True)
        return read_dataset(res.dataset_path), res

    ds, res = accuracy_rounds(plan, run_once, options.log)
    write_netcdf(ds, res.dataset_path)
    return res


def accuracy_rounds(plan: Plan, run_once, log=print):
    """The rounds of an accuracy-driven sweep (:func:`run_to_targets`) with any runner:
    ``run_once(plan) -> (dataset, handle)``; returns the last round's dataset, its ``accuracy``
    attribute set, and its handle."""
    from .analysis.scenes import achieved_errors_by_size, largest_errors

    sweep = plan.sweep
    targets = sweep.targets()
    budget = sweep.budget
    rounds = []
    status = "budget exhausted"
    for k in range(1, (budget.max_rounds if budget else 8) + 1):
        ds, handle = run_once(plan)
        by_size = achieved_errors_by_size(ds, targets)
        achieved = largest_errors(by_size)
        spent = {"cpu_seconds": float(ds.attrs.get("cpu_seconds_total", 0.0)),
                 "site_updates": float(ds.attrs.get("site_updates_total", 0.0))}
        R = sweep.realisations
        rounds.append({"round": k, "realisations": R, **spent, "achieved": achieved,
                       "achieved_by_size": {s: {q: {"fit" if L is None else str(L): e for L, e in v.items()}
                                                for q, v in keys.items()} for s, keys in by_size.items()}})
        ratios = [achieved[s][q] / t for s, tq in targets.items() for q, t in tq.items()]
        worst = max(ratios)
        log(f"accuracy round {k}: realisations {R}, " + ", ".join(
            f"{s}.{q} {achieved[s][q]:.3g} (target {t:g})" for s, tq in targets.items() for q, t in tq.items()))
        if worst <= 1.0:
            status = "targets met"
            break
        sizes = sorted(set(sweep.axes.L))
        factors = size_factors(by_size, targets, sizes)
        capped = False
        if budget is not None:
            key = "cpu_seconds" if budget.cpu_seconds is not None else "site_updates"
            limit = budget.cpu_seconds if budget.cpu_seconds is not None else budget.site_updates
            if spent[key] <= 0:
                break
            now = {L: sweep.realisations_for(L) for L in sizes}
            factors, capped = within_budget(factors, now, cost_per_realisation(plan, key), spent[key], limit)
        if k == (budget.max_rounds if budget else 8):
            status = "round limit reached"
            break
        new_R = grown_realisations(R, factors, capped)
        before, after = _per_size(R, sizes), _per_size(new_R, sizes)
        if after == before:
            break  # not one more block fits in the budget
        grown = [L for L in sizes if after[L] > before[L]]
        log(f"accuracy: next round adds realisations at L = {', '.join(map(str, grown))}")
        sweep = sweep.model_copy(update={"realisations": new_R})
        plan = plan_sweep(sweep)
    summary = {"status": status, "targets": targets, "budget": budget.model_dump() if budget else None,
               "rounds": rounds}
    log(f"accuracy: {status} after {len(rounds)} round(s)")
    ds.attrs["accuracy"] = json.dumps(summary)
    return ds, handle


def _per_size(R, sizes) -> dict[int, int]:
    return {L: R[L] if isinstance(R, dict) else R for L in sizes}
