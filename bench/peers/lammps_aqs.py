#!/usr/bin/env python3
"""bench/peers/lammps_aqs.py — memsweep's AQS steps run by LAMMPS (the PyPI wheel), for the peer
benchmark of bench/peers/run.sh.

What it does, in order:

1. Reads a state exported by `memsweep export FILE --format xyz` (the first frame, memsweep's
   inherent state) and the strain path of a memsweep run (`memsweep export FILE` curve CSV,
   column `strain`), and the FIRE parameters and force tolerance of a memsweep config (TOML).
2. Writes the state as a LAMMPS data file (2D, triclinic box 0..L with tilt xy = γL, types 1 =
   radius 0.5 and 2 = radius 0.7, masses 1) and the Hertz pair law as a `pair_style table`
   file: N points uniform in r² from r_in = INNER·σᵢⱼ to σᵢⱼ for each of the three pairs, with the
   exact end derivatives (FPRIME). With the RSQ keyword, the same N in `pair_style table spline N`
   and the cutoff equal to the last point, LAMMPS's internal table is the file's points, so the
   table is exact at its nodes and a cubic spline in r² between them.
3. Measures how far that table is from exact Hertz (docs/physics.md §2, ε = 1 − r/σᵢⱼ,
   V = ε^2.5/2.5, |f| = ε^1.5/σᵢⱼ): `pair_write` through LAMMPS's own interpolation on a grid of
   points that falls between the table's nodes (its values printed to 15 digits), over the overlaps ε that the run's contacts
   actually have; and per particle, max_i |F_i(LAMMPS) − F_i(exact)| on the start and end states
   (an independent numpy evaluation with memsweep's Lees-Edwards minimum image, §3).
4. Does not minimize the start state: it reports max_i |F_i| of it under the table (`run 0`).
5. Runs the AQS steps: for step k, `change_box all xy final γ_k·L remap units box` (the affine
   simple shear x ← x + Δγ·y of atoms and box, §6), then `minimize 0 ftol maxiter maxeval` with
   `min_style fire` (FIRE 2.0) and `min_modify norm max`, so that it stops on
   max_i |F_i| < ftol, memsweep's criterion (§5). Each step is timed (perf_counter) around these
   two commands: everything LAMMPS does for a step (the box change and remap, the minimizer
   setup with its neighbor-list build, the FIRE loop, the end-of-run thermo output).
6. Writes OUT/lammps_steps.csv (per step: strain, σ, energy, FIRE iterations, force
   evaluations, max|F|, wall seconds, stopping criterion) and OUT/lammps_summary.json.

Stress: LAMMPS's `compute pressure NULL virial` gives, in 2D and LJ units, the virial pressure
tensor P_xy = (1/A) Σ_{i<j} r^x_ij f^y_ij with A = L·L the box area, r_ij = r_i − r_j and f_ij the
force on i from j (no kinetic part: the `NULL` temperature). memsweep's shear stress is
σ = (1/L²) ∂U/∂γ = −(1/L²) Σ_{i<j} r^x_ij f^y_ij (docs/physics.md §6), the same sum over the same
area with the opposite sign, so σ = −P_xy exactly; the energy is LAMMPS's `pe` with
`thermo_modify norm no` (the total U, as in memsweep's /curves/energy). Both are checked against
memsweep's values at the start state and against the numpy evaluation.

FIRE: memsweep's [minimizer] parameters map onto `min_modify` as timestep = dt0,
tmax = dt_max/dt0, tmin = dt_min/dt0, delaystep = n_delay, dtgrow = f_inc, dtshrink = f_dec,
alpha0, alphashrink = f_alpha, integrator eulerimplicit (memsweep's semi-implicit Euler),
halfstepback yes, initialdelay yes. Where the two implementations differ (the mixing norm, the
extra force evaluation after a reset, dmax, at least one iteration) is listed in README.md;
`dmax` is set so large that it never limits a step (memsweep has no such cap).
"""
import argparse
import json
import math
import os
import re
import sys
import time
import tomllib

import numpy as np

ALPHA = 2.5


# ---------------------------------------------------------------------------------------------
# input
def read_xyz_frame(path):
    """First frame of memsweep's extended XYZ: (positions N×2, radii N, box side L, strain γ)."""
    with open(path) as f:
        n = int(f.readline())
        header = f.readline()
        lat = [float(v) for v in re.search(r'Lattice="([^"]*)"', header).group(1).split()]
        strain = float(re.search(r"\bstrain=(\S+)", header).group(1))
        props = re.search(r"Properties=(\S+)", header).group(1).split(":")
        cols, c = {}, 0
        for name, _kind, width in zip(props[0::3], props[1::3], props[2::3]):
            cols[name] = (c, c + int(width))
            c += int(width)
        pos = np.empty((n, 2))
        rad = np.empty(n)
        for i in range(n):
            w = f.readline().split()
            a, _ = cols["pos"]
            pos[i] = float(w[a]), float(w[a + 1])
            rad[i] = float(w[cols["radius"][0]])
    box_l = lat[0]
    if abs(lat[4] - box_l) > 1e-12 * box_l or lat[1] != 0.0:
        sys.exit(f"{path}: expected a square box with memsweep's lattice layout, got {lat}")
    if abs(lat[3] - strain * box_l) > 1e-9 * box_l:
        sys.exit(f"{path}: tilt {lat[3]} is not strain·L = {strain * box_l}")
    return pos, rad, box_l, strain


def read_strain_path(path):
    """Strain of every step of a memsweep curve CSV (row 0 = the start state)."""
    with open(path) as f:
        head = f.readline().strip().split(",")
        k = head.index("strain")
        return [float(line.split(",")[k]) for line in f if line.strip()]


def fire_from_config(path):
    """FIRE parameters and ftol of a memsweep config's [minimizer], with memsweep's defaults."""
    m = dict(ftol=1e-12, dt0=0.1, dt_max=1.0, dt_min=1e-4, n_delay=5, f_inc=1.1, f_dec=0.5,
             alpha0=0.1, f_alpha=0.99)
    skin = 0.25
    if path:
        with open(path, "rb") as f:
            c = tomllib.load(f)
        m.update({k: v for k, v in c.get("minimizer", {}).items() if k in m})
        skin = c.get("neighbors", {}).get("skin", skin)
    return m, skin


# ---------------------------------------------------------------------------------------------
# the exact model (docs/physics.md §2, §3, §6), independent of LAMMPS
def exact(pos, rad, box_l, gamma, chunk=256):
    """Exact Hertz on real positions in the sheared box: energy U, forces (N×2), σ, contacts'
    overlaps ε, per-particle max |F|."""
    n = len(pos)
    sy = pos[:, 1].copy()
    sx = pos[:, 0] - gamma * sy  # reduced (shear-frame) coordinates, r = (s_x + γ s_y, s_y)
    forces = np.zeros((n, 2))
    u = wxy = 0.0
    eps_all = []
    for a in range(0, n, chunk):
        b = min(n, a + chunk)
        dsx = sx[a:b, None] - sx[None, :]
        dsy = sy[a:b, None] - sy[None, :]
        dsx -= box_l * np.round(dsx / box_l)
        dsy -= box_l * np.round(dsy / box_l)
        dx = dsx + gamma * dsy
        dy = dsy
        r = np.sqrt(dx * dx + dy * dy)
        sig = rad[a:b, None] + rad[None, :]
        idx = np.arange(a, b)
        r[idx - a, idx] = np.inf
        eps = 1.0 - r / sig
        c = eps > 0.0
        e = np.where(c, eps, 0.0)
        fmag = np.where(c, e * np.sqrt(e) / sig, 0.0)  # ε^1.5/σ, evaluated as memsweep does
        fx = fmag * dx / np.where(c, r, 1.0)
        fy = fmag * dy / np.where(c, r, 1.0)
        forces[a:b, 0] = fx.sum(axis=1)
        forces[a:b, 1] = fy.sum(axis=1)
        u += 0.5 * (e * e * np.sqrt(e)).sum() / ALPHA
        wxy += 0.5 * (dx * fy).sum()
        eps_all.append(eps[c & (idx[:, None] < np.arange(n)[None, :])])
    return dict(energy=u, forces=forces, sigma=-wxy / box_l**2, eps=np.concatenate(eps_all),
                fmax=float(np.sqrt((forces**2).sum(axis=1)).max()))


# ---------------------------------------------------------------------------------------------
# LAMMPS files
def R(x):
    """Shortest round-trip text of a float (numpy scalars included)."""
    return repr(float(x))


def write_data(path, pos, types, box_l, tilt):
    with open(path, "w") as f:
        f.write(f"memsweep state, N = {len(pos)} (bench/peers/lammps_aqs.py)\n\n")
        f.write(f"{len(pos)} atoms\n2 atom types\n\n")
        f.write(f"0 {R(box_l)} xlo xhi\n0 {R(box_l)} ylo yhi\n-0.5 0.5 zlo zhi\n")
        f.write(f"{R(tilt)} 0 0 xy xz yz\n\nMasses\n\n1 1\n2 1\n\nAtoms # atomic\n\n")
        for i, (p, t) in enumerate(zip(pos, types)):
            f.write(f"{i + 1} {t} {R(p[0])} {R(p[1])} 0\n")


def table_grid(sig, npts, inner):
    """The table's nodes, as LAMMPS computes them for RSQ: r² uniform from (inner σ)² to σ²."""
    rlo = inner * sig
    rsq = rlo * rlo + (sig * sig - rlo * rlo) * np.arange(npts) / (npts - 1)
    r = np.sqrt(rsq)
    r[-1] = sig
    return rlo, r


def write_table(path, sigmas, npts, inner):
    """Hertz V = ε^2.5/2.5 and |f| = ε^1.5/σ at the nodes, with FPRIME = d|f|/dr at both ends."""
    with open(path, "w") as f:
        f.write("# Hertz, V = eps^2.5/2.5, F = -dV/dr = eps^1.5/sigma, eps = 1 - r/sigma "
                "(bench/peers/lammps_aqs.py)\n")
        for (i, j), sig in sigmas.items():
            rlo, r = table_grid(sig, npts, inner)
            eps = np.clip(1.0 - r / sig, 0.0, None)
            v = eps**2.5 / ALPHA
            fr = eps**1.5 / sig
            fplo = -1.5 * math.sqrt(1.0 - inner) / sig**2  # d|f|/dr = −1.5 ε^0.5/σ²
            f.write(f"\nHZ{i}{j}\nN {npts} RSQ {R(rlo)} {R(sig)} FPRIME {R(fplo)} 0.0\n\n")
            for k in range(npts):
                f.write(f"{k + 1} {R(r[k])} {R(v[k])} {R(fr[k])}\n")


# ---------------------------------------------------------------------------------------------
def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--xyz", required=True, help="memsweep export --format xyz of the start state")
    ap.add_argument("--curve", help="memsweep curve CSV: the strain path (default k·dgamma)")
    ap.add_argument("--config", help="memsweep config TOML: FIRE parameters, ftol, skin")
    ap.add_argument("--steps", type=int, default=200, help="AQS steps (the first of the path)")
    ap.add_argument("--dgamma", type=float, default=1e-4, help="Δγ when no --curve is given")
    ap.add_argument("--ftol", type=float, help="max_i |F_i| tolerance (default: the config's)")
    ap.add_argument("--npts", type=int, default=400000, help="table points per pair")
    ap.add_argument("--inner", type=float, default=0.8,
                    help="table inner cutoff as a fraction of σ_ij (a closer pair is an error)")
    ap.add_argument("--tabstyle", default="spline", choices=["spline", "linear"])
    ap.add_argument("--pair", default="table", choices=["table", "lepton"],
                    help="table: pair_style table (default); lepton: the exact expression "
                         "through pair_style lepton (slower)")
    ap.add_argument("--check-points", type=int, default=400001,
                    help="pair_write points per pair for the table check (0: skip)")
    ap.add_argument("--maxiter", type=int, default=10_000_000)
    ap.add_argument("--out", required=True, help="output directory")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    fire, skin = fire_from_config(a.config)
    ftol = a.ftol if a.ftol is not None else fire["ftol"]

    pos, rad, box_l, gamma0 = read_xyz_frame(a.xyz)
    n = len(pos)
    if gamma0 != 0.0:
        sys.exit("the start state must be at strain 0")
    types = np.where(rad < 0.6, 1, 2)
    if not np.all(np.isin(rad, (0.5, 0.7))):
        sys.exit("radii must be 0.5 and 0.7 (docs/physics.md §1)")
    if a.curve:
        path = read_strain_path(a.curve)
        if len(path) < a.steps + 1:
            sys.exit(f"{a.curve} has {len(path) - 1} steps, fewer than --steps {a.steps}")
        gammas = path[1:a.steps + 1]
    else:
        gammas = [k * a.dgamma for k in range(1, a.steps + 1)]

    sigmas = {(1, 1): 1.0, (1, 2): 1.2, (2, 2): 1.4}
    data = os.path.join(a.out, "start.data")
    table = os.path.join(a.out, "hertz.table")
    write_data(data, pos, types, box_l, 0.0)
    write_table(table, sigmas, a.npts, a.inner)

    from lammps import lammps  # noqa: E402  (after argument errors, which need no LAMMPS)

    log = os.path.join(a.out, "lammps.log")
    lmp = lammps(cmdargs=["-screen", "none", "-log", log, "-nocite"])
    tm = fire["dt_max"] / fire["dt0"]
    tmin = fire["dt_min"] / fire["dt0"]
    fire_cmd = (f"min_modify norm max integrator eulerimplicit halfstepback yes initialdelay yes "
                f"tmax {tm!r} tmin {tmin!r} delaystep {fire['n_delay']} dtgrow {fire['f_inc']!r} "
                f"dtshrink {fire['f_dec']!r} alpha0 {fire['alpha0']!r} "
                f"alphashrink {fire['f_alpha']!r} dmax 1.0e6")
    if a.pair == "table":
        pair = f"pair_style table {a.tabstyle} {a.npts}\n" + "\n".join(
            f"pair_coeff {i} {j} {table} HZ{i}{j} {sig!r}" for (i, j), sig in sigmas.items())
    else:
        pair = "pair_style lepton 1.4\n" + "\n".join(
            f'pair_coeff {i} {j} "(1-r/{sig!r})^2.5/2.5" {sig!r}' for (i, j), sig in sigmas.items())
    lmp.commands_string(f"""
units lj
dimension 2
atom_style atomic
boundary p p p
atom_modify map array
read_data {data}
{pair}
neighbor {skin!r} bin
neigh_modify delay 0 every 1 check yes
fix flat all enforce2d
compute pv all pressure NULL virial
variable fi atom sqrt(fx*fx+fy*fy)
compute fmax all reduce max v_fi
thermo_style custom step pe c_pv[4] c_fmax
thermo_modify norm no format float %.17g
thermo 0
timestep {fire['dt0']!r}
min_style fire
{fire_cmd}
""")
    version = lmp.version()

    def observe():
        """(σ = −P_xy, U, max_i |F_i|) of the current state."""
        pxy = lmp.extract_compute("pv", 0, 1)[3]
        return -pxy, lmp.get_thermo("pe"), lmp.extract_compute("fmax", 0, 0)

    def lammps_state():
        x = np.ctypeslib.as_array(lmp.gather_atoms("x", 1, 3)).reshape(n, 3)[:, :2].copy()
        f = np.ctypeslib.as_array(lmp.gather_atoms("f", 1, 3)).reshape(n, 3)[:, :2].copy()
        xy = lmp.extract_box()[2]
        return x, f, xy / box_l

    def force_check(label):
        x, f, g = lammps_state()
        ex = exact(x, rad, box_l, g)
        d = np.sqrt(((f - ex["forces"]) ** 2).sum(axis=1))
        s, e, fm = observe()
        return dict(state=label, gamma=g, lammps_fmax=fm, exact_fmax=ex["fmax"],
                    max_force_difference=float(d.max()), lammps_sigma=s, exact_sigma=ex["sigma"],
                    lammps_energy=e, exact_energy=ex["energy"],
                    eps_min=float(ex["eps"].min()), eps_max=float(ex["eps"].max()),
                    contacts=int(len(ex["eps"])))

    lmp.command("run 0")
    start = force_check("start")
    print(f"[lammps] start state under the table: max|F_i| = {start['lammps_fmax']:.3e} "
          f"(exact Hertz {start['exact_fmax']:.3e}; max|F_lammps − F_exact| = "
          f"{start['max_force_difference']:.2e}); σ = {start['lammps_sigma']:.17g} "
          f"(exact {start['exact_sigma']:.17g})", flush=True)

    # AQS
    rows = []
    t_loop = time.perf_counter()
    for k, g in enumerate(gammas, 1):
        s0 = lmp.get_thermo("step")
        t0 = time.perf_counter()
        lmp.command(f"change_box all xy final {g * box_l!r} remap units box")
        lmp.command(f"minimize 0.0 {ftol!r} {a.maxiter} {a.maxiter}")
        dt = time.perf_counter() - t0
        s, e, fm = observe()
        rows.append([k, g, s, e, int(lmp.get_thermo("step") - s0), fm, dt])
    t_loop = time.perf_counter() - t_loop
    end = force_check("end")
    print(f"[lammps] end state: max|F_i| = {end['lammps_fmax']:.3e} (exact Hertz "
          f"{end['exact_fmax']:.3e}; max|F_lammps − F_exact| = "
          f"{end['max_force_difference']:.2e})", flush=True)

    # the table against exact Hertz, through LAMMPS's own interpolation (pair_write), on the
    # overlaps in use (the start and end states' contacts)
    eps_lo = min(start["eps_min"], end["eps_min"])
    eps_hi = max(start["eps_max"], end["eps_max"])
    table_err = {}
    if a.check_points:
        for (i, j), sig in sigmas.items():
            fn = os.path.join(a.out, f"pair_write_{i}{j}.txt")
            if os.path.exists(fn):
                os.remove(fn)
            # a grid in r that does not line up with the nodes (odd count, r-uniform)
            lo = float(sig * (1 - 1.2 * eps_hi))
            lmp.command(f"pair_write {i} {j} {a.check_points} r {R(lo)} {sig!r} {fn} CHECK")
            w = np.loadtxt(fn, skiprows=5)
            v, fr = w[:, 2], w[:, 3]
            # the grid as pair_write computes it (r = lo + k·dr), not its 15-digit print of r
            r = lo + (sig - lo) / (a.check_points - 1) * np.arange(a.check_points)
            assert np.abs(r - w[:, 1]).max() < 1e-14 * sig
            eps = 1.0 - r / sig
            m = eps > 0
            eps, v, fr = eps[m], v[m], fr[m]
            fe = eps * np.sqrt(eps) / sig
            ve = eps * eps * np.sqrt(eps) / ALPHA
            df = np.abs(fr - fe)
            k = int(df.argmax())
            rel = {f"eps_ge_{t:g}": float((df / fe)[eps >= t].max())
                   for t in (1e-6, 1e-5, 1e-4, 1e-3, 1e-2)}
            table_err[f"{i}{j}"] = dict(
                sigma=sig, points=int(m.sum()), eps_max=float(eps.max()),
                max_abs_force_error=float(df[k]), at_eps=float(eps[k]),
                max_rel_force_error=rel,
                max_rel_force_error_in_use=float((df / fe)[eps >= eps_lo].max()),
                max_abs_energy_error=float(np.abs(v - ve).max()),
                max_rel_energy_error_eps_ge_1em4=float((np.abs(v - ve) / ve)[eps >= 1e-4].max()))
            os.remove(fn)
    lmp.close()

    logtext = open(log).read()
    crit = re.findall(r"Stopping criterion = (.*)", logtext)[-len(rows):] if rows else []
    evals = [int(x) for x in re.findall(r"Iterations, force evaluations = \d+ (\d+)",
                                        logtext)][-len(rows):] if rows else []
    with open(os.path.join(a.out, "lammps_steps.csv"), "w") as f:
        f.write("step,strain,stress,energy,iterations,evaluations,fmax,wall_s,stop\n")
        for r, ev, c in zip(rows, evals, crit):
            f.write(f"{r[0]},{r[1]!r},{r[2]!r},{r[3]!r},{r[4]},{ev},{r[5]:.6e},{r[6]:.6e},{c}\n")
    summary = dict(
        lammps_version=version, n=n, box_l=box_l, steps=len(rows), ftol=ftol,
        fire=fire, min_modify=fire_cmd, timestep=fire["dt0"], skin=skin,
        pair=a.pair, table=dict(style=a.tabstyle, points=a.npts, inner_fraction=a.inner,
                   spacing_rsq={f"{i}{j}": (s * s - (a.inner * s) ** 2) / (a.npts - 1)
                                for (i, j), s in sigmas.items()},
                   errors=table_err, eps_range_in_use=[eps_lo, eps_hi]),
        start=start, end=end, loop_seconds=t_loop,
        step_seconds_sum=sum(r[6] for r in rows),
        iterations=sum(r[4] for r in rows), evaluations=sum(evals),
        stops={c: crit.count(c) for c in set(crit)})
    with open(os.path.join(a.out, "lammps_summary.json"), "w") as f:
        json.dump(summary, f, indent=1)
    if rows:
        print(f"[lammps] {len(rows)} steps in {t_loop:.2f} s ({1e3 * t_loop / len(rows):.2f} "
              f"ms/step), {summary['iterations'] / len(rows):.1f} FIRE iterations/step; stops "
              f"{summary['stops']}", flush=True)
    for pr, e in table_err.items():
        print(f"[lammps] table {pr}: max |f_table − f_exact| = {e['max_abs_force_error']:.2e} "
              f"(at ε = {e['at_eps']:.2e}); max relative force error "
              + ", ".join(f"{k[7:]}: {x:.1e}" for k, x in e["max_rel_force_error"].items())
              + f"; energy max abs error {e['max_abs_energy_error']:.1e}", flush=True)


if __name__ == "__main__":
    main()
