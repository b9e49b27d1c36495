#!/usr/bin/env python3
"""Compares two sweep files of the same tasks run with different minimizer settings (the
equivalence study of BENCHMARKS.md): per (protocol, xi, amplitude) group, the seed means of
sigma_max, gamma_0, loop_area, the number and mean size of last-cycle stress drops and
MSD(t, t-1), with 95 % Student-t intervals, and the paired difference (same seed = same initial
state in both files) with its interval. A quantity is 'equivalent' when the paired-difference
interval contains 0. Usage: compare.py REFERENCE.h5 OTHER.h5 > table.md
"""
import math
import sys

import h5py
import numpy as np

T975 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
        2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
        2.060, 2.056, 2.052, 2.048, 2.045, 2.042]


def t975(df):
    return T975[df - 1] if df <= 30 else 1.960 + 2.4 / df


def mean_ci(x):
    x = np.asarray([v for v in x if np.isfinite(v)], dtype=float)
    n = len(x)
    if n < 2:
        return (x.mean() if n else math.nan), math.nan, n
    return x.mean(), t975(n - 1) * x.std(ddof=1) / math.sqrt(n), n


def load(path):
    f = h5py.File(path, "r")
    t = f["tasks"]
    done = t["status"][:] == 2
    rows = {}
    ndrop = f["summary/stress_drops_last_cycle"][:]
    doff = t["drop_offset"][:]
    size = f["drops/size"][:]
    for r in np.nonzero(done)[0]:
        key = (int(t["protocol"][r]), float(t["xi"][r]) if t["protocol"][r] == 1 else -1.0, float(t["amplitude"][r]))
        sizes = size[doff[r]:doff[r] + ndrop[r]]
        rows[(key, int(t["seed"][r]))] = {
            "sigma_max": f["summary/sigma_max"][r],
            "gamma_0": f["summary/gamma_0"][r],
            "loop_area": f["summary/loop_area"][r],
            "drops": float(ndrop[r]),
            "drop_size": float(sizes.mean()) if len(sizes) else math.nan,
            "msd": f["msd"][r, :],
            "fire_iterations": float(f["summary/fire_iterations"][r]),
            "hessian_products": float(f["summary/hessian_products"][r]),
            "wall": float(t["wall_seconds"][r]),
        }
    return rows, f.attrs["config_text"]


def fmt(m, c):
    return f"{m:.4g} ± {c:.2g}" if np.isfinite(c) else f"{m:.4g}"


def main():
    a, _ = load(sys.argv[1])
    b, _ = load(sys.argv[2])
    keys = sorted({k for k, _ in a} & {k for k, _ in b})
    print("| group | quantity | reference | other | paired difference | equivalent |")
    print("|---|---|---|---|---|---|")
    n_eq = n_all = 0
    for key in keys:
        seeds = sorted(s for (k, s) in a if k == key and (k, s) in b)
        proto = "aqs" if key[0] == 0 else f"aqrd xi={key[1]:g}"
        label = f"{proto} A={key[2]:g} (n={len(seeds)})"
        quantities = ["sigma_max", "gamma_0", "loop_area", "drops", "drop_size"]
        tmax = len(a[(key, seeds[0])]["msd"])
        for q in quantities + [f"msd[{t}]" for t in (1, 2, tmax // 2, tmax)]:
            def get(d, s):
                if q.startswith("msd["):
                    return float(d[(key, s)]["msd"][int(q[4:-1]) - 1])
                return float(d[(key, s)][q])
            xa = [get(a, s) for s in seeds]
            xb = [get(b, s) for s in seeds]
            d = [u - v for u, v in zip(xb, xa) if np.isfinite(u) and np.isfinite(v)]
            ma, ca, _ = mean_ci(xa)
            mb, cb, _ = mean_ci(xb)
            md, cd, nd = mean_ci(d)
            if all(v == 0.0 for v in d):
                eq = "yes (identical)"
            elif np.isfinite(cd):
                eq = "yes" if abs(md) <= cd else "**no**"
            else:
                eq = "n/a"
            n_all += 1
            n_eq += eq.startswith("yes")
            print(f"| {label} | {q} | {fmt(ma, ca)} | {fmt(mb, cb)} | {fmt(md, cd)} | {eq} |")
    ia = sum(v["fire_iterations"] for v in a.values())
    ib = sum(v["fire_iterations"] for v in b.values())
    ha = sum(v["hessian_products"] for v in a.values())
    hb = sum(v["hessian_products"] for v in b.values())
    wa = sum(v["wall"] for v in a.values())
    wb = sum(v["wall"] for v in b.values())
    # Tasks that reach a limit cycle (reference MSD of the last cycle below 1e-15) must reach it
    # in the other file too: a drift in a few tasks (e.g. a translation of the packing per
    # cycle) can hide inside a wide interval of the mean.
    floor = 1e-15
    cyc = [k for k in a if k in b and a[k]["msd"][-1] < floor]
    worst = max((b[k]["msd"][-1] for k in cyc), default=0.0)
    off = [k for k in cyc if b[k]["msd"][-1] >= floor]
    print()
    print(f"{n_eq} of {n_all} comparisons equivalent (paired 95 % interval contains 0).")
    print(f"Limit cycles: {len(cyc)} tasks have MSD(T) < {floor:g} in the reference; "
          f"in the other file the largest of theirs is {worst:.2g}"
          + (f", and {len(off)} are above {floor:g}: **check**." if off else " (all below)."))
    print(f"Force evaluations: {ia:.3g} → {ib:.3g} ({ib / ia:.2f}×); Hessian products: {ha:.3g} → {hb:.3g}; "
          f"task wall time: {wa:.0f} s → {wb:.0f} s ({wb / wa:.2f}×).")


if __name__ == "__main__":
    main()
