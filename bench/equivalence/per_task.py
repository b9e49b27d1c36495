#!/usr/bin/env python3
"""Task-by-task equivalence of the presets' minimizer with plain FIRE (BENCHMARKS.md,
"Equivalence study").

Usage: per_task.py PLAIN.h5 PLAIN13.h5 PRESETS.h5 > table.md

The three files hold the same tasks (same job seed, seeds, amplitudes): PLAIN is plain FIRE 2.0
at the config's ftol, PLAIN13 plain FIRE at ftol = 1e-13 (a perturbation of ~1e-12 in every
state), PRESETS the presets' options (branch continuation, Newton polish). Per task:

* chaotic: whether plain FIRE itself resolves the task chaotically — PLAIN and PLAIN13 differ by
  more than 1e-9 in sigma at some step (a plastic event whose outcome depends on the minimizer's
  details); where it is not, the presets must give the same trajectory (|d sigma| <= 1e-9 at every
  step, docs/physics.md §12: correct minimizers agree where no event is chaotic);
* the energy balance of every step in every file: U(k) - U(k-1) <= W(k) + 1e-12 (|U(k)| + |U(k-1) + W(k)|)
  (W the stored work of the drive);
* locked: MSD(T, T-1) < 1e-20 (the packing repeats its last cycle to the numerical floor).

Per group it prints the counts; then the list of tasks that are not chaotic but differ.
"""
import sys

import h5py
import numpy as np

SIGMA_TOL = 1e-9
LOCK = 1e-20


def load(path):
    f = h5py.File(path, "r")
    t = f["tasks"]
    out = {}
    for r in range(len(t["id"])):
        if t["status"][r] != 2:
            continue
        o, n = int(t["curve_offset"][r]), int(t["curve_length"][r])
        key = (int(t["protocol"][r]), float(t["xi"][r]) if t["protocol"][r] == 1 else -1.0,
               float(t["amplitude"][r]), int(t["seed"][r]))
        out[key] = {
            "stress": f["curves/stress"][o:o + n],
            "energy": f["curves/energy"][o:o + n],
            "work": f["curves/work"][o:o + n],
            "msd": f["msd"][r, :],
            "redone": int(f["summary/steps_redone"][r]),
            "continued": int(f["summary/steps_continued"][r]),
            "evals": int(f["summary/fire_iterations"][r]),
            "wall": float(t["wall_seconds"][r]),
        }
    return out


def balance_violations(row):
    u, w = row["energy"], row["work"]
    du = np.diff(u)
    tau = 1e-12 * (np.abs(u[1:]) + np.abs(u[:-1] + w[1:]))
    return int(np.sum(du > w[1:] + tau))


def main():
    plain, plain13, presets = (load(p) for p in sys.argv[1:4])
    keys = sorted(set(plain) & set(plain13) & set(presets))
    groups = {}
    differing = []
    for k in keys:
        a, b, c = plain[k], plain13[k], presets[k]
        chaos = float(np.max(np.abs(a["stress"] - b["stress"])))
        dev = float(np.max(np.abs(a["stress"] - c["stress"])))
        g = groups.setdefault(k[:3], {"n": 0, "chaotic": 0, "same": 0, "same_of_nonchaotic": 0,
                                      "balance": [0, 0, 0], "locked": [0, 0, 0], "redone": 0,
                                      "continued": 0, "steps": 0, "evals": [0, 0], "wall": [0.0, 0.0]})
        g["n"] += 1
        g["chaotic"] += chaos > SIGMA_TOL
        g["same"] += dev <= SIGMA_TOL
        if chaos <= SIGMA_TOL:
            g["same_of_nonchaotic"] += dev <= SIGMA_TOL
            if dev > SIGMA_TOL:
                differing.append((k, chaos, dev))
        for i, row in enumerate((a, b, c)):
            g["balance"][i] += balance_violations(row)
            g["locked"][i] += row["msd"][-1] < LOCK
        g["redone"] += c["redone"]
        g["continued"] += c["continued"]
        g["steps"] += len(c["stress"]) - 1
        g["evals"][0] += a["evals"]
        g["evals"][1] += c["evals"]
        g["wall"][0] += a["wall"]
        g["wall"][1] += c["wall"]
    print("| group | tasks | plain FIRE chaotic | presets = plain (σ ≤ 1e-9 at every step) | of the non-chaotic | energy-balance violations plain / plain13 / presets | locked plain / plain13 / presets | presets: steps continued, redone | force evaluations plain → presets | wall s plain → presets |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for k, g in sorted(groups.items()):
        name = ("aqs" if k[0] == 0 else f"aqrd ξ={k[1]:g}") + f" A={k[2]:g}"
        nonchaotic = g["n"] - g["chaotic"]
        print(f"| {name} | {g['n']} | {g['chaotic']} | {g['same']} | {g['same_of_nonchaotic']} / {nonchaotic} "
              f"| {' / '.join(map(str, g['balance']))} | {' / '.join(map(str, g['locked']))} "
              f"| {g['continued']} of {g['steps']}, {g['redone']} "
              f"| {g['evals'][0]} → {g['evals'][1]} ({g['evals'][0] / max(g['evals'][1], 1):.1f}×) "
              f"| {g['wall'][0]:.0f} → {g['wall'][1]:.0f} |")
    print()
    if differing:
        print("Non-chaotic tasks where the presets differ from plain FIRE (max |Δσ| plain vs plain13, plain vs presets):")
        for k, chaos, dev in differing:
            print(f"- {k}: {chaos:.1e}, {dev:.1e}")
    else:
        print("Every task that plain FIRE does not resolve chaotically has the same trajectory with the presets.")


if __name__ == "__main__":
    main()
