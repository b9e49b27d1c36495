#!/usr/bin/env python3
"""The study's claims, checked one by one on a sweep file and its report (docs/validation.md).

Usage: scripts/validation_claims.py SWEEP.h5 REPORT_DIR > claims.md

REPORT_DIR is what `memsweep report SWEEP.h5 -o REPORT_DIR` wrote (groups.csv, msd.csv,
xi_summary.csv, fits.csv); the per-seed values (for fits over seeds, and the stress drops) are
read from the sweep file itself, only from rows whose status is done. Prints Markdown: one
section per claim with the numbers it rests on. Every interval is a two-sided 95 % interval:
Student t over seeds for means (as in the report), the t interval of an ordinary least-squares
slope (n − 2 degrees of freedom) for power laws, the report's paired bootstrap for κ₀(ξ).

Definitions used here beyond docs/physics.md (§ numbers there):
* effective strain e = √κ₀(ξ)·γ̃max, κ₀(ξ) the report's ratio of seed means; AQS: e = γmax (§11);
* yielding strain e_y of a protocol: where the elastic line σ = μ_e·e (μ_e the secant
  σ/e at the smallest amplitude) meets the plateau (σ at the largest amplitude): e_y = σ_plateau/μ_e;
* a loop measure (γ₀, I) counts as resolved when it exceeds 1e-6 of the loop's own scale (γmax,
  resp. σmax·γmax), as in the report's figures: below that it is the round-off of a
  reversible loop, and it is left out of the power-law fits (and counted).
"""
import csv
import math
import sys

import h5py
import numpy as np

# Two-sided 95 % quantiles t(0.975, df) of Student's t (standard tables, e.g. Abramowitz &
# Stegun Table 26.10); for df > 30 the normal 1.960 is within 2 %.
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
        9: 2.262, 10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131,
        16: 2.120, 17: 2.110, 18: 2.101, 19: 2.093, 20: 2.086, 21: 2.080, 22: 2.074,
        23: 2.069, 24: 2.064, 25: 2.060, 26: 2.056, 27: 2.052, 28: 2.048, 29: 2.045,
        30: 2.042}
RESOLVED = 1e-6


def t975(df):
    if df < 1:
        return math.nan
    return T975.get(df, 1.960)


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def num(s):
    return float(s) if s not in ("", "NaN", "nan") else math.nan


def ols(x, y):
    """Slope, its 95 % half width and the intercept of y = a + b x (least squares)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = len(x)
    if n < 2 or np.ptp(x) == 0:
        return math.nan, math.nan, math.nan, n
    xm, ym = x.mean(), y.mean()
    sxx = ((x - xm) ** 2).sum()
    b = ((x - xm) * (y - ym)).sum() / sxx
    a = ym - b * xm
    if n < 3:
        return b, math.nan, a, n
    s2 = ((y - a - b * x) ** 2).sum() / (n - 2)
    return b, t975(n - 2) * math.sqrt(s2 / sxx), a, n


def mean_ci(v):
    v = np.asarray([x for x in v if np.isfinite(x)], float)
    if len(v) == 0:
        return math.nan, math.nan, 0
    if len(v) == 1:
        return v[0], math.nan, 1
    return v.mean(), t975(len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v)), len(v)


def fmt(x, d=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.{d}g}"


def pm(m, h, d=3):
    if not math.isfinite(m):
        return "—"
    if not math.isfinite(h):
        return f"{fmt(m, d)} (1 seed)"
    return f"{fmt(m, d)} ± {fmt(h, 2)}"


def loglog_interp(e, table):
    """The AQS value at effective strain e: linear interpolation of ln y on ln e between the
    two AQS amplitudes around e (NaN outside the AQS range or where a value is not positive)."""
    pts = sorted((k, v) for k, v in table.items() if math.isfinite(v))
    for (e0, y0), (e1, y1) in zip(pts, pts[1:]):
        if e0 <= e <= e1:
            if y0 <= 0 or y1 <= 0:
                return math.nan
            w = math.log(e / e0) / math.log(e1 / e0)
            return math.exp((1 - w) * math.log(y0) + w * math.log(y1))
    if pts and any(abs(e / k - 1) < 1e-9 for k, _ in pts):
        return dict(pts)[min(pts, key=lambda kv: abs(kv[0] - e))[0]]
    return math.nan


def nearest_log(e, keys):
    """The key nearest to e on a log scale, if within a factor 1.5 (else None)."""
    if not keys:
        return None
    k = min(keys, key=lambda k: abs(math.log(k / e)))
    return k if abs(math.log(k / e)) < math.log(1.5) else None


def ks_2samp(a, b):
    """Two-sample Kolmogorov–Smirnov statistic D and its asymptotic p-value
    (Q_KS(λ) = 2 Σ (−1)^{k−1} exp(−2k²λ²), λ = (√m + 0.12 + 0.11/√m)·D, m = n₁n₂/(n₁+n₂);
    Numerical Recipes §14.3)."""
    a, b = np.sort(a), np.sort(b)
    if len(a) == 0 or len(b) == 0:
        return math.nan, math.nan
    grid = np.concatenate([a, b])
    d = np.max(np.abs(np.searchsorted(a, grid, side="right") / len(a)
                      - np.searchsorted(b, grid, side="right") / len(b)))
    m = len(a) * len(b) / (len(a) + len(b))
    lam = (math.sqrt(m) + 0.12 + 0.11 / math.sqrt(m)) * d
    if lam < 1e-3:
        return d, 1.0
    p = 2 * sum((-1) ** (k - 1) * math.exp(-2 * k * k * lam * lam) for k in range(1, 101))
    return d, min(max(p, 0.0), 1.0)


class Sweep:
    def __init__(self, path, report):
        f = h5py.File(path, "r")
        done = f["tasks/status"][:] == 2
        self.n = int(f.attrs["n"])
        self.cycles = int(f.attrs["cycles"])
        self.root_n3 = math.sqrt(self.n / 3)
        self.rows = np.flatnonzero(done)
        g = lambda k: f[k][:][done]
        self.protocol = g("tasks/protocol")
        self.xi = g("tasks/xi")
        self.amplitude = g("tasks/amplitude")
        self.seed = g("tasks/seed")
        for k in ["sigma_max", "gamma_0", "loop_area", "kappa0", "kappa_end",
                  "pattern_variance_end", "pattern_variance0", "pattern_variance0_aqs",
                  "lock_cycle",
                  "lock_period", "stress_drops_last_cycle"]:
            setattr(self, k, g("summary/" + k))
        self.msd = f["msd"][:][done]
        offs, counts = g("tasks/drop_offset"), self.stress_drops_last_cycle
        size = f["drops/size"]
        self.drops = [size[int(o):int(o) + int(c)] for o, c in zip(offs, counts)]
        self.kappa0_xi = {num(r["xi"]): (num(r["kappa0"]), num(r["kappa0_ci_low"]),
                                         num(r["kappa0_ci_high"]))
                          for r in read_csv(f"{report}/xi_summary.csv")}
        self.sqk = np.array([1.0 if p == 0 else math.sqrt(self.kappa0_xi[x][0])
                             for p, x in zip(self.protocol, self.xi)])
        gt = np.where(self.protocol == 0, self.amplitude, self.amplitude / self.root_n3)
        self.strain_amplitude = gt
        self.e = self.sqk * gt
        # Rescaled measures (§11): σ̃max/√κ₀, √κ₀·γ̃₀, Ĩ.
        self.s = self.sigma_max / self.sqk
        self.g0 = self.gamma_0 * self.sqk
        self.i = self.loop_area

    def groups(self):
        """(label, mask) per protocol (AQS, then AQRD by ξ)."""
        out = []
        if np.any(self.protocol == 0):
            out.append(("AQS", self.protocol == 0))
        for x in sorted(set(self.xi[self.protocol == 1])):
            out.append((f"AQRD ξ = {x:g}", (self.protocol == 1) & (self.xi == x)))
        return out

    def amplitudes(self, mask):
        return sorted(set(self.amplitude[mask]))


def claim1(sw, report):
    print("## 1. κ₀(ξ) decreases as a power of ξ\n")
    print("| ξ | seeds | κ₀ (95 % bootstrap) | μ₀_AQRD | μ₀_AQS |\n|---|---|---|---|---|")
    for r in read_csv(f"{report}/xi_summary.csv"):
        print(f"| {fmt(num(r['xi']))} | {r['kappa0_seeds']} | {fmt(num(r['kappa0']), 4)} "
              f"[{fmt(num(r['kappa0_ci_low']), 4)}, {fmt(num(r['kappa0_ci_high']), 4)}] | "
              f"{fmt(num(r['mu0_aqrd_mean']), 4)} | {fmt(num(r['mu0_aqs_mean']), 4)} |")
    for r in read_csv(f"{report}/fits.csv"):
        if r["quantity"] == "kappa0":
            print(f"\nFit κ₀ = A·ξ^β over {r['n_xi']} ξ: **β = {fmt(num(r['beta']))}** "
                  f"[{fmt(num(r['beta_ci_low']))}, {fmt(num(r['beta_ci_high']))}], "
                  f"A = {fmt(num(r['A']))} [{fmt(num(r['A_ci_low']))}, {fmt(num(r['A_ci_high']))}] "
                  f"(bootstrap over seeds, {r['bootstrap_valid']} valid resamples).")
        if r["quantity"] == "F0_ratio":
            print(f"Fit 𝔉₀/𝔉₀^AQS = A·ξ^β: β = {fmt(num(r['beta']))} "
                  f"[{fmt(num(r['beta_ci_low']))}, {fmt(num(r['beta_ci_high']))}].")
    print()


def per_amplitude(sw, mask, values):
    rows = []
    for a in sw.amplitudes(mask):
        m = mask & (sw.amplitude == a)
        rows.append((a, float(np.mean(sw.e[m])), mean_ci(values[m])))
    return rows


def claim2(sw):
    print("## 2. σmax linear in the effective strain, then a plateau; yielding near e ≈ 0.04\n")
    print("σmax (AQS) and σ̃max/√κ₀ (AQRD), mean ± 95 % t interval over seeds, and the secant "
          "σ/e relative to its value at the smallest amplitude.\n")
    print("| protocol | e | σ/√κ₀ | secant / secant(e_min) |\n|---|---|---|---|")
    ey = {}
    for label, mask in sw.groups():
        rows = per_amplitude(sw, mask, sw.s)
        sec0 = rows[0][2][0] / rows[0][1]
        for a, e, (m, h, n) in rows:
            print(f"| {label} | {fmt(e)} | {pm(m, h)} | {fmt(m / e / sec0)} |")
        ey[label] = rows[-1][2][0] / sec0 if len(rows) > 1 else math.nan
    print("\nYielding strain e_y = σ_plateau/μ_e (the elastic line through the smallest amplitude "
          "meets the stress at the largest):\n")
    print("| protocol | e_y |\n|---|---|")
    for k, v in ey.items():
        print(f"| {k} | {fmt(v)} |")
    print()


def fit_power(sw, mask, values, scale, emax):
    """OLS slope of ln value on ln e over seeds and amplitudes with e ≤ emax, resolved values."""
    m = mask & (sw.e <= emax * (1 + 1e-9))
    ok = m & (values > RESOLVED * scale)
    b, h, a, n = ols(np.log(sw.e[ok]), np.log(values[ok]))
    return b, h, n, int(np.sum(m & ~ok))


def claim3(sw):
    print("## 3. √κ₀·γ̃₀ and Ĩ collapse onto AQS; γ₀ ∝ e², I ∝ e³ at small amplitude\n")
    print("Seed means with their t intervals, and the ratio of the AQRD mean to the AQS curve at "
          "the same effective strain (the AQS seed means interpolated log-log between the two "
          "AQS amplitudes around e; 1 = collapse).\n")
    print("| protocol | e | √κ₀·γ̃₀ | ratio to AQS | Ĩ | ratio to AQS | locked seeds |\n"
          "|---|---|---|---|---|---|---|")
    aqs_g, aqs_i = {}, {}
    for label, mask in sw.groups():
        for a in sw.amplitudes(mask):
            m = mask & (sw.amplitude == a)
            e = float(np.mean(sw.e[m]))
            g = mean_ci(sw.g0[m])
            i = mean_ci(sw.i[m])
            # Means at round-off (a reversible loop in every seed) are not compared.
            g_ok = g[0] > RESOLVED * e
            i_ok = i[0] > RESOLVED * e * float(np.mean(sw.s[m]))
            if label == "AQS":
                aqs_g[e] = g[0] if g_ok else math.nan
                aqs_i[e] = i[0] if i_ok else math.nan
                rg = ri = math.nan
            else:
                rg = g[0] / loglog_interp(e, aqs_g) if g_ok else math.nan
                ri = i[0] / loglog_interp(e, aqs_i) if i_ok else math.nan
            locked = int(np.sum(sw.lock_period[m] > 0))
            print(f"| {label} | {fmt(e)} | {pm(g[0], g[1])} | {fmt(rg)} | "
                  f"{pm(i[0], i[1])} | {fmt(ri)} | {locked}/{int(np.sum(m))} |")
    print("\nPower laws over the seeds at e ≤ 0.02 (the pre-yielding amplitudes), least squares of "
          "ln y on ln e; values at round-off left out:\n")
    print("| protocol | γ₀ exponent (expected 2) | points (left out) | I exponent (expected 3) "
          "| points (left out) |\n|---|---|---|---|---|")
    for label, mask in sw.groups():
        gb, gh, gn, gl = fit_power(sw, mask, sw.g0, sw.e, 0.02)
        ib, ih, inn, il = fit_power(sw, mask, sw.i, sw.s * sw.e, 0.02)
        print(f"| {label} | {pm(gb, gh)} | {gn} ({gl}) | {pm(ib, ih)} | {inn} ({il}) |")
    print()


def claim4(sw):
    print("## 4. MSD(t, t−1): exponential decay to a limit cycle below yielding, a plateau above\n")
    print("Median over seeds of MSD(t, t−1) at t = 1, 2, 5, T; locked seeds (a limit cycle of "
          "period 1 or 2 by t = T, threshold 1e-16, §9), their lock cycle t*, and the decay rate "
          "λ of ln MSD before locking (per seed, mean ± t interval).\n")
    T = sw.cycles
    ts = sorted({t for t in (1, 2, 5, T) if t <= T})
    head = " | ".join(f"t = {t}" for t in ts)
    print(f"| protocol | e | {head} | locked | t* | λ |\n|---|---|" + "---|" * len(ts) + "---|---|---|")
    for label, mask in sw.groups():
        for a in sw.amplitudes(mask):
            m = mask & (sw.amplitude == a)
            med = [float(np.median(sw.msd[m][:, t - 1])) for t in ts]
            locked = sw.lock_period[m] > 0
            tstar = mean_ci(sw.lock_cycle[m][locked])
            rates = []
            for row in sw.msd[m]:
                v = [(t + 1, x) for t, x in enumerate(row) if x > 1e-16]
                if len(v) >= 2:
                    b, _, _, _ = ols([t for t, _ in v], [math.log(x) for _, x in v])
                    rates.append(-b)
            lam = mean_ci(rates)
            print(f"| {label} | {fmt(float(np.mean(sw.e[m])))} | "
                  + " | ".join(fmt(x, 2) for x in med)
                  + f" | {int(np.sum(locked))}/{int(np.sum(m))} | {pm(tstar[0], tstar[1], 2)} | "
                  f"{pm(lam[0], lam[1], 2)} |")
    print()


def claim5(sw):
    print("## 5. 𝔉/𝔉₀^AQS and κ at the end of the run: constant below e ≈ 0.04, changing above\n")
    print("Per task 𝔉(end)/𝔉₀^AQS, the change of 𝔉 over the run 𝔉(end)/𝔉₀, and κ(end)/κ₀ "
          "(AQRD), mean ± t interval over seeds.\n")
    print("| protocol | e | 𝔉(end)/𝔉₀^AQS | 𝔉(end)/𝔉₀ | κ(end)/κ₀ |\n|---|---|---|---|---|")
    for label, mask in sw.groups():
        if label == "AQS":
            continue
        for a in sw.amplitudes(mask):
            m = mask & (sw.amplitude == a)
            f = mean_ci(sw.pattern_variance_end[m] / sw.pattern_variance0_aqs[m])
            f0 = mean_ci(sw.pattern_variance_end[m] / sw.pattern_variance0[m])
            k = mean_ci(sw.kappa_end[m] / sw.kappa0[m])
            print(f"| {label} | {fmt(float(np.mean(sw.e[m])))} | {pm(f[0], f[1])} | "
                  f"{pm(f0[0], f0[1])} | {pm(k[0], k[1])} |")
    print()


def claim6(sw):
    print("## 6. Last-cycle stress-drop sizes collapse under the same rescaling\n")
    print("Drops of the last cycle pooled over seeds: AQS |Δσ|, AQRD |Δσ̃|/√κ₀; quartiles, and "
          "the two-sample Kolmogorov–Smirnov test of each AQRD distribution against the AQS one at "
          "the nearest effective strain (on a log scale, within a factor 1.5; its e is given).\n")
    print("| protocol | e | drops | q1 | median | q3 | AQS e compared | KS D | p |\n"
          "|---|---|---|---|---|---|---|---|---|")
    aqs = {}
    for label, mask in sw.groups():
        for a in sw.amplitudes(mask):
            rows = np.flatnonzero(mask & (sw.amplitude == a))
            pooled = np.concatenate([sw.drops[r] / sw.sqk[r] for r in rows]) if len(rows) else []
            e = float(np.mean(sw.e[rows]))
            if label == "AQS":
                aqs[e] = pooled
            d, p, near = math.nan, math.nan, None
            if label != "AQS" and len(pooled):
                near = nearest_log(e, [k for k in aqs if len(aqs[k])])
                if near is not None:
                    d, p = ks_2samp(pooled, aqs[near])
            q = np.percentile(pooled, [25, 50, 75]) if len(pooled) else [math.nan] * 3
            print(f"| {label} | {fmt(e)} | {len(pooled)} | {fmt(q[0])} | {fmt(q[1])} | "
                  f"{fmt(q[2])} | {fmt(near)} | {fmt(d)} | {fmt(p, 2)} |")
    print()


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sw = Sweep(sys.argv[1], sys.argv[2])
    print(f"<!-- scripts/validation_claims.py {sys.argv[1]} {sys.argv[2]}: {len(sw.rows)} done "
          f"rows, N = {sw.n}, T = {sw.cycles} -->\n")
    claim1(sw, sys.argv[2])
    claim2(sw)
    claim3(sw)
    claim4(sw)
    claim5(sw)
    claim6(sw)


if __name__ == "__main__":
    main()
