#!/usr/bin/env python3
"""Cost versus N (issue 14): `memsweep bench` on the standard state of configs/paper.toml at
other N (φ, Hertz, ftol = 1e-13, the presets' minimizer; everything but [system] n as in the
preset), one core, and the growth exponent of each cost between successive N and over the whole
range (least squares of ln cost on ln N).

    scripts/bench_scaling.py [N ...]      (default 512 2048 8192 32768)
    STEPS=100 MEMSWEEP=target/release/memsweep CPU=1 scripts/bench_scaling.py

Per N it prints ms per AQS and AQRD step, FIRE iterations (force evaluations) and Hessian
products per step, factorizations, steps by continuation, the quench time and the peak resident
memory of the bench process (ru_maxrss of the child), and writes the JSON of each bench and a
Markdown table into $OUT (default bench-scaling/). Python 3 standard library only.
The study preset runs plain FIRE (`continuation = false`); CONTINUATION=1 measures branch
continuation instead, which is used only where it was checked against plain FIRE (N ≤ 8192 among
others: docs/physics.md §12), and UNCHECKED=1 also sets `continuation_unchecked = true` to
measure the continuation above N = 8192 too.
About 10 minutes for the default N at STEPS = 100 on one core of the development VM.
"""
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = os.environ.get("MEMSWEEP", str(ROOT / "target/release/memsweep"))
STEPS = int(os.environ.get("STEPS", "100"))
CPU = os.environ.get("CPU", "1")
OUT = Path(os.environ.get("OUT", "bench-scaling"))
NS = [int(a) for a in sys.argv[1:]] or [512, 2048, 8192, 32768]

KEYS = [
    ("ms_per_aqs_step", "AQS ms/step"),
    ("fire_iterations_per_aqs_step", "AQS force evals/step"),
    ("hessian_products_per_aqs_step", "AQS Hessian products/step"),
    ("factorizations_aqs", "AQS factorizations"),
    ("steps_continued_aqs", "AQS steps by continuation"),
    ("ms_per_aqrd_step", "AQRD ms/step"),
    ("fire_iterations_per_aqrd_step", "AQRD force evals/step"),
    ("factorizations_aqrd", "AQRD factorizations"),
    ("steps_continued_aqrd", "AQRD steps by continuation"),
    ("ns_per_particle_force", "force ns/particle"),
    ("quench_seconds", "quench s"),
    ("peak_rss_mib", "peak RSS MiB"),
]


def config_for(n: int) -> Path:
    text = (ROOT / "configs/paper.toml").read_text()
    new, count = re.subn(r"(?m)^n = \d+", f"n = {n}", text, count=1)
    if count != 1:
        sys.exit("configs/paper.toml: no 'n = …' line in [system]")
    # The study preset runs plain FIRE; CONTINUATION=1 measures the continuation (where it is
    # checked), UNCHECKED=1 the continuation everywhere.
    if os.environ.get("CONTINUATION") == "1" or os.environ.get("UNCHECKED") == "1":
        line = "continuation = true"
        if os.environ.get("UNCHECKED") == "1":
            line = "continuation_unchecked = true\n" + line
        new, count = re.subn(r"(?m)^continuation = (true|false)", line, new, count=1)
        if count != 1:
            sys.exit("configs/paper.toml: no 'continuation = …' line in [minimizer]")
    p = OUT / f"paper-n{n}.toml"
    p.write_text(new)
    return p


def bench(n: int) -> dict:
    cfg = config_for(n)
    cmd = ["taskset", "-c", CPU, BIN, "bench", "--config", str(cfg), "--steps", str(STEPS),
           "--scheduler-tasks", "1000", "--json"]
    env = dict(os.environ, HDF5_USE_FILE_LOCKING="FALSE")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    out, err = proc.stdout.read().decode(), proc.stderr.read().decode()
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"N = {n}: memsweep bench failed:\n{err}")
    r = json.loads(out.strip().splitlines()[-1])
    # ru_maxrss is in KiB on Linux; taskset execs memsweep, so the child is the bench itself.
    r["peak_rss_mib"] = usage.ru_maxrss / 1024.0
    (OUT / f"bench-n{n}.json").write_text(json.dumps(r, indent=1) + "\n")
    return r


def exponent(ns, vals):
    pts = [(math.log(n), math.log(v)) for n, v in zip(ns, vals) if v > 0]
    if len(pts) < 2:
        return float("nan")
    mx = sum(p[0] for p in pts) / len(pts)
    my = sum(p[1] for p in pts) / len(pts)
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    return sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    rows = {}
    for n in NS:
        print(f"N = {n}: memsweep bench --steps {STEPS} …", flush=True)
        rows[n] = bench(n)
        print(f"  AQS {rows[n]['ms_per_aqs_step']:.2f} ms/step, AQRD {rows[n]['ms_per_aqrd_step']:.2f} ms/step, "
              f"peak {rows[n]['peak_rss_mib']:.0f} MiB", flush=True)
    commit = rows[NS[0]].get("commit", "?")
    lines = [f"memsweep {commit}, {STEPS} steps per protocol from the inherent state, one core (taskset -c {CPU})", "",
             "| quantity | " + " | ".join(f"N = {n}" for n in NS) + " | exponent (all N) | exponent between successive N |",
             "|---|" + "---|" * len(NS) + "---|---|"]
    for key, name in KEYS:
        vals = [float(rows[n][key]) for n in NS]
        steps = [f"{exponent(NS[i:i + 2], vals[i:i + 2]):.2f}" for i in range(len(NS) - 1)]
        cells = " | ".join(f"{v:.4g}" for v in vals)
        lines.append(f"| {name} | {cells} | {exponent(NS, vals):.2f} | {', '.join(steps)} |")
    table = "\n".join(lines)
    (OUT / "scaling.md").write_text(table + "\n")
    print(table)


if __name__ == "__main__":
    main()
