#!/usr/bin/env python3
"""bench/peers/compare.py — the comparison printed by run.sh: σ(γ) of LAMMPS against memsweep's
plain-FIRE run step by step (and the presets against both), FIRE iterations per step, cost per
step and per force evaluation, and the LAMMPS/memsweep ratios, from the files of one run.sh run
(WORK/r1 … WORK/rR). Writes WORK/comparison.json beside the printed text."""
import argparse
import json
import math
import os
import statistics as st

import numpy as np

REL = 1e-9  # a step "differs" when |Δσ| > REL·|σ|


def curve(path):
    """memsweep curve CSV -> dict of arrays (row 0 = the start state)."""
    d = np.genfromtxt(path, delimiter=",", names=True)
    return {k: d[k] for k in d.dtype.names}


def lammps_curve(path):
    with open(path) as f:
        head = f.readline().strip().split(",")
        rows = [line.strip().split(",") for line in f if line.strip()]
    out = {h: np.array([float(r[i]) for r in rows]) for i, h in enumerate(head) if h != "stop"}
    out["stop"] = [r[head.index("stop")] for r in rows]
    return out


def drops(sigma, threshold):
    """Steps k (1-based) where σ falls by more than threshold while γ rises (the ramp)."""
    return [k for k in range(1, len(sigma)) if sigma[k] < sigma[k - 1] - threshold]


def agreement(a, b, drops_a, drops_b):
    """σ of two runs over the same steps 0..K: max |Δσ|, relative, the steps beyond REL."""
    d = np.abs(a - b)
    rel = d / np.abs(a)
    bad = [int(k) for k in np.nonzero(rel > REL)[0]]
    first = bad[0] if bad else None
    return dict(max_abs=float(d.max()), max_rel=float(rel.max()),
                max_abs_over_max_sigma=float(d.max() / np.abs(a).max()),
                steps_beyond=len(bad), first_beyond=first,
                first_at_drop=None if first is None else (first in drops_a or first in drops_b),
                max_rel_before_first=float(rel[:first].max()) if first else float(rel.max()))


def spread(xs):
    return f"{st.median(xs):.4g} [{min(xs):.4g}, {max(xs):.4g}]"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", required=True)
    ap.add_argument("--repeats", type=int, required=True)
    ap.add_argument("--steps", type=int, required=True)
    ap.add_argument("--lammps", default="400000",
                    help="table sizes of the LAMMPS runs (folders lammps_N), comma-separated")
    a = ap.parse_args()
    variants = a.lammps.split(",")
    K = a.steps
    reps = []
    for r in range(1, a.repeats + 1):
        d = os.path.join(a.work, f"r{r}")
        rep = {}
        for v in variants:
            ld = os.path.join(d, f"lammps_{v}")
            rep["lmp" + v] = lammps_curve(os.path.join(ld, "lammps_steps.csv"))
            rep["lmp_sum" + v] = json.load(open(os.path.join(ld, "lammps_summary.json")))
        for c in ("plain", "presets"):
            rep[c] = curve(os.path.join(d, f"{c}_csv", "curves", "task_0.csv"))
            rep[c + "_json"] = json.load(open(os.path.join(d, f"{c}.json")))
        reps.append(rep)
    results = {}
    for vi, v in enumerate(variants):
        for x in reps:
            x["lmp"], x["lmp_sum"] = x["lmp" + v], x["lmp_sum" + v]
        results[v] = section(reps, K, a, full=(vi == 0))
        if vi + 1 < len(variants):
            print("\n" + "=" * 100 + "\n")
    json.dump(results, open(os.path.join(a.work, "comparison.json"), "w"), indent=1)


def section(reps, K, a, full):
    """The comparison for one LAMMPS variant (memsweep-only lines when full)."""
    r0 = reps[0]
    n = r0["plain_json"]["n"]
    box_l = r0["plain_json"]["box_l"]
    ls = r0["lmp_sum"]
    ftol = ls["ftol"]
    thr = 100 * ftol * math.sqrt(n / 3) / box_l  # docs/physics.md §9 drop threshold
    out = []
    p = out.append

    # σ: the start state and the K ramp steps
    sp = r0["plain"]["stress"][:K + 1]
    spr = r0["presets"]["stress"][:K + 1]
    gp = r0["plain"]["strain"][:K + 1]
    sl = np.concatenate([[ls["start"]["lammps_sigma"]], r0["lmp"]["stress"][:K]])
    gl = np.concatenate([[0.0], r0["lmp"]["strain"][:K]])
    assert np.array_equal(gp, gl), "LAMMPS did not follow memsweep's strain path"
    same = all(np.array_equal(x["plain"]["stress"], r0["plain"]["stress"])
               and np.array_equal(x["presets"]["stress"], r0["presets"]["stress"])
               and np.array_equal(x["lmp"]["stress"], r0["lmp"]["stress"]) for x in reps)
    dp, dl, dpr = drops(sp, thr), drops(sl, thr), drops(spr, thr)
    agr = {"lammps_vs_plain": agreement(sp, sl, dp, dl),
           "presets_vs_plain": agreement(sp, spr, dp, dpr),
           "lammps_vs_presets": agreement(spr, sl, dpr, dl)}
    t = ls["table"]
    worst = max(t["errors"].values(), key=lambda e: e["max_abs_force_error"]) if t["errors"] else None
    p(f"Peer benchmark: LAMMPS {ls['lammps_version']} (PyPI wheel) vs memsweep "
      f"{r0['plain_json'].get('memsweep_version', '')}".rstrip())
    p(f"  N = {n}, L = {box_l:.10g}, {K} AQS steps of Δγ = {gp[1]:g} from the standard state "
      f"(seed 0, ftol {ftol:g}); max_i |F_i| < {ftol:g}; {a.repeats} repeat(s), one core")
    if ls.get("pair") == "lepton":
        p("  LAMMPS pair law: pair_style lepton, exact Hertz")
    else:
        p(f"  LAMMPS pair law: pair_style table {t['style']} {t['points']}, r² uniform from "
          f"{t['inner_fraction']}σ to σ (Δr² = {t['spacing_rsq']['11']:.2e}σ²/σ11² ...)")
    if worst:
        p(f"  table vs exact Hertz (pair_write, ε up to {1.2 * t['eps_range_in_use'][1]:.3g}): "
          f"max |Δf| = {worst['max_abs_force_error']:.2e} (at ε = {worst['at_eps']:.1e}); "
          f"max relative |Δf|/f: ε ≥ 1e-5: "
          f"{max(e['max_rel_force_error']['eps_ge_1e-05'] for e in t['errors'].values()):.1e}, "
          f"ε ≥ 1e-4: {max(e['max_rel_force_error']['eps_ge_0.0001'] for e in t['errors'].values()):.1e}, "
          f"ε ≥ 1e-3: {max(e['max_rel_force_error']['eps_ge_0.001'] for e in t['errors'].values()):.1e}; "
          f"energy max |ΔV| = {max(e['max_abs_energy_error'] for e in t['errors'].values()):.1e}")
        p(f"  contacts in use: ε from {t['eps_range_in_use'][0]:.2e} to "
          f"{t['eps_range_in_use'][1]:.3f}; max relative |Δf|/f over them "
          f"{max(e['max_rel_force_error_in_use'] for e in t['errors'].values()):.1e}")
    s0, s1 = ls["start"], ls["end"]
    p(f"  start state (memsweep's, not minimized again): max|F_i| = {s0['lammps_fmax']:.2e} "
      f"under LAMMPS, {s0['exact_fmax']:.2e} exact; σ0 LAMMPS − memsweep = "
      f"{s0['lammps_sigma'] - sp[0]:.1e} (relative {abs(s0['lammps_sigma'] - sp[0]) / abs(sp[0]):.1e})")
    p(f"  LAMMPS end state: max|F_i| = {s1['lammps_fmax']:.2e} under LAMMPS, "
      f"{s1['exact_fmax']:.2e} under exact Hertz (max per-particle |F_lammps − F_exact| "
      f"{s1['max_force_difference']:.1e})")
    p(f"  stopping criteria of LAMMPS's minimizations: {ls['stops']}")
    p("")
    p(f"σ(γ) step by step over steps 0..{K} (repeat 1; every repeat identical: {same}); "
      f"'beyond' = |Δσ| > {REL:g}·|σ|:")
    for k, v in agr.items():
        fb = ("none" if v["first_beyond"] is None else
              f"step {v['first_beyond']} (γ = {gp[v['first_beyond']]:.4f}), "
              f"{'at' if v['first_at_drop'] else 'not at'} a stress drop")
        p(f"  {k:18s} max |Δσ| = {v['max_abs']:.2e} (relative {v['max_rel']:.1e}; "
          f"/max|σ| {v['max_abs_over_max_sigma']:.1e}); beyond at {v['steps_beyond']} of {K + 1} "
          f"steps; first: {fb}; before it max relative {v['max_rel_before_first']:.1e}")
    p(f"  stress drops (> {thr:.1e}, §9) over the ramp: memsweep plain {len(dp)} at {dp}; "
      f"LAMMPS {len(dl)} at {dl}; presets {len(dpr)} at {dpr}")
    p("")

    # iterations per step over the ramp
    ev_p = r0["plain"]["evaluations"][1:K + 1]
    ev_pr = r0["presets"]["evaluations"][1:K + 1]
    it_l = r0["lmp"]["iterations"][:K]
    ev_l = r0["lmp"]["evaluations"][:K]
    tot = len(r0["plain"]["evaluations"]) - 1

    def itstat(x):
        return f"mean {np.mean(x):.1f}, median {np.median(x):.0f} [{x.min():.0f}, {x.max():.0f}]"
    p(f"FIRE work per step over the {K} ramp steps:")
    p(f"  LAMMPS FIRE iterations         {itstat(it_l)}")
    p(f"  LAMMPS force evaluations       {itstat(ev_l)}")
    p(f"  memsweep plain force evals     {itstat(ev_p)}  (all {tot} steps of its task: "
      f"mean {np.mean(r0['plain']['evaluations'][1:]):.1f})")
    pj = r0["presets_json"]
    p(f"  memsweep presets force evals   {itstat(ev_pr)}  (all {tot} steps: mean "
      f"{np.mean(r0['presets']['evaluations'][1:]):.1f}, plus {pj['hessian_products'] / tot:.1f} "
      f"Hessian products per step; {pj['steps_continued']} of {tot} steps by continuation)")
    p("")

    # cost
    def per_rep(f):
        return [f(x) for x in reps]
    lm_ms = per_rep(lambda x: 1e3 * x["lmp_sum"]["step_seconds_sum"] / x["lmp_sum"]["steps"])
    pl_ms = per_rep(lambda x: 1e3 * x["plain_json"]["wall_seconds"] / x["plain_json"]["steps"])
    pr_ms = per_rep(lambda x: 1e3 * x["presets_json"]["wall_seconds"] / x["presets_json"]["steps"])
    # memsweep plain FIRE: the ramp's share of the task's force evaluations (an estimate)
    share = float(ev_p.sum() / r0["plain"]["evaluations"][1:].sum())
    pl_ramp_ms = per_rep(lambda x: 1e3 * x["plain_json"]["wall_seconds"] * share / K)
    lm_ns = per_rep(lambda x: 1e9 * x["lmp_sum"]["step_seconds_sum"] / (n * x["lmp_sum"]["evaluations"]))
    pl_ns = per_rep(lambda x: 1e9 * x["plain_json"]["wall_seconds"]
                    / (n * x["plain"]["evaluations"][1:].sum()))
    nl = ls["steps"]
    p(f"Cost, median [min, max] over {a.repeats} repeat(s):")
    p(f"  LAMMPS            {spread(lm_ms)} ms/step  (its {nl} steps; box change + minimize)")
    p(f"  memsweep plain    {spread(pl_ms)} ms/step  (wall_seconds / {tot}: every step of the "
      f"task, ramp and cycle)")
    p(f"                    {spread(pl_ramp_ms)} ms/step  (estimate for the {K} ramp steps: the "
      f"wall time × the ramp's share {share:.3f} of the force evaluations)")
    p(f"  memsweep presets  {spread(pr_ms)} ms/step  (wall_seconds / {tot})")
    p(f"  per force evaluation and particle: LAMMPS {spread(lm_ns)} ns, memsweep plain "
      f"{spread(pl_ns)} ns")
    p("")
    rat = dict(
        lammps_over_plain=[x / y for x, y in zip(lm_ms, pl_ms)],
        lammps_over_plain_ramp=[x / y for x, y in zip(lm_ms, pl_ramp_ms)],
        lammps_over_presets=[x / y for x, y in zip(lm_ms, pr_ms)],
        lammps_over_plain_per_evaluation=[x / y for x, y in zip(lm_ns, pl_ns)])
    p("Ratios (per repeat, then median [min, max]):")
    same_steps = nl == tot
    p(f"  LAMMPS / memsweep plain     {spread(rat['lammps_over_plain'])}  (ms/step; "
      + ("the same steps)" if same_steps else f"LAMMPS's {nl} ramp steps vs memsweep's {tot})"))
    if not same_steps:
        p(f"  LAMMPS / memsweep plain     {spread(rat['lammps_over_plain_ramp'])}  (ms/step, "
          "memsweep's ramp estimate)")
    p(f"  LAMMPS / memsweep presets   {spread(rat['lammps_over_presets'])}  (ms/step)")
    p(f"  LAMMPS / memsweep plain     {spread(rat['lammps_over_plain_per_evaluation'])}  "
      "(per force evaluation)")
    print("\n".join(out))
    return dict(agreement=agr, drops=dict(plain=dp, lammps=dl, presets=dpr),
                ms_per_step=dict(lammps=lm_ms, plain=pl_ms, plain_ramp_estimate=pl_ramp_ms,
                                 presets=pr_ms),
                ns_per_particle_evaluation=dict(lammps=lm_ns, plain=pl_ns), ratios=rat,
                repeats_identical=same, table=t, lammps_start=s0, lammps_end=s1)

if __name__ == "__main__":
    main()
