#!/usr/bin/env python3
"""Scaling of the dashpot CLI with problem size (stdlib only).

Runs the release binary over space stations of the bundled large layout
(models/station_large.toml: 100 bays, 35-rung wings) with the longest frame
element `element_size` from one element per member down to 3.75 cm, i.e.
from ~4.5e3 to ~1.0e6 DOF, and records per stage the wall time and the
peak resident memory reported by /usr/bin/time -v. Uniform elements keep
every size well conditioned (see models/README.md, "Conditioning"):

  info      generate + assemble (dashpot info)
  modes     20 lowest modes, shift-invert Lanczos + Sturm check (dashpot modes)
  certify   closed loop with the bundled station controller + certificate
  damped    20 lowest damped closed-loop modes (dashpot modes --damped)
  simulate  20 generalised-alpha steps of an impulse on a wing tip

Writes benches/results/scaling.csv, scaling.md (table, fitted log-log
exponents, machine) and scaling.svg (time and memory against DOF).

    cargo build --release
    python3 benches/scaling.py [--max-dof 1100000] [--timeout 1200] [--bin target/release/dashpot]

A stage that times out or fails is recorded and not run at larger sizes.
"""
import argparse
import csv
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "benches", "results")
# longest element (m); None = one element per member
SIZES = [None, 2.0, 0.9, 0.4, 0.18, 0.08, 0.0375]
STAGES = ["info", "modes", "certify", "damped", "simulate"]
COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]

SCENARIO = """
[time]
scheme = "generalized_alpha"
rho_inf = 0.9
dt = 0.01
duration = 0.2

[output]
every = 10
scene_every = 1000000
node_sets = ["wing1_tip"]

[[case]]
name = "impulse"
[[case.force]]
node_set = "wing1_tip"
dir = "uz"
scale = 5.0
function = "impulse"
start = 0.0
duration = 0.02
"""


def timed(cmd, timeout):
    """Runs cmd under /usr/bin/time -v; returns (ok, wall_s, peak_bytes, stderr tail, stdout)."""
    full = ["/usr/bin/time", "-v"] + cmd
    t0 = time.time()
    try:
        p = subprocess.run(full, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return False, time.time() - t0, None, "timeout", ""
    wall = time.time() - t0
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr)
    peak = int(m.group(1)) * 1024 if m else None
    w = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)", p.stderr)
    if w:
        parts = [float(x) for x in w.group(1).split(":")]
        wall = sum(x * 60 ** i for i, x in enumerate(reversed(parts)))
    tail = "\n".join(l for l in p.stderr.splitlines() if l.strip() and not l.startswith("\t"))[-400:]
    return p.returncode == 0, wall, peak, tail, p.stdout


def fit(points):
    """Least squares y = c x^a in log-log space; returns (c, a) or None."""
    pts = [(math.log(x), math.log(y)) for x, y in points if x > 0 and y and y > 0]
    if len(pts) < 2:
        return None
    n = len(pts)
    mx = sum(p[0] for p in pts) / n
    my = sum(p[1] for p in pts) / n
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    if sxx == 0:
        return None
    a = sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx
    return math.exp(my - a * mx), a


def machine():
    cpu = ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    mem = ""
    try:
        with open("/proc/meminfo") as f:
            kb = int(f.readline().split()[1])
            mem = f"{kb / 1024 / 1024:.0f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    return f"{cpu or platform.processor()}, {os.cpu_count()} cores, {mem} RAM, {platform.system()} {platform.release()}"


def loglog_svg(panels, path, width=980, height=420):
    """Writes a hand-made SVG with one log-log panel per entry of `panels`:
    each is (title, ylabel, [(label, [(x, y), ...], dashed?), ...])."""
    pw = width / len(panels)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'font-family="sans-serif" font-size="12">',
           f'<rect width="{width}" height="{height}" fill="white"/>']
    for k, (title, ylabel, series) in enumerate(panels):
        x0, y0 = k * pw + 70, 40
        w, h = pw - 100, height - 100
        xs = [x for _, pts, _ in series for x, y in pts if x > 0 and y and y > 0]
        ys = [y for _, pts, _ in series for x, y in pts if x > 0 and y and y > 0]
        if not xs:
            continue
        lx0, lx1 = math.floor(math.log10(min(xs))), math.ceil(math.log10(max(xs)))
        ly0, ly1 = math.floor(math.log10(min(ys))), math.ceil(math.log10(max(ys)))
        lx1 = max(lx1, lx0 + 1)
        ly1 = max(ly1, ly0 + 1)

        def px(x):
            return x0 + (math.log10(x) - lx0) / (lx1 - lx0) * w

        def py(y):
            return y0 + h - (math.log10(y) - ly0) / (ly1 - ly0) * h

        out.append(f'<text x="{x0 + w / 2}" y="{y0 - 15}" text-anchor="middle" font-size="14">{title}</text>')
        out.append(f'<rect x="{x0}" y="{y0}" width="{w}" height="{h}" fill="none" stroke="black"/>')
        for e in range(lx0, lx1 + 1):
            X = px(10 ** e)
            out.append(f'<line x1="{X}" y1="{y0}" x2="{X}" y2="{y0 + h}" stroke="#ddd"/>')
            out.append(f'<text x="{X}" y="{y0 + h + 16}" text-anchor="middle">1e{e}</text>')
        for e in range(ly0, ly1 + 1):
            Y = py(10 ** e)
            out.append(f'<line x1="{x0}" y1="{Y}" x2="{x0 + w}" y2="{Y}" stroke="#ddd"/>')
            out.append(f'<text x="{x0 - 6}" y="{Y + 4}" text-anchor="end">1e{e}</text>')
        out.append(f'<text x="{x0 + w / 2}" y="{y0 + h + 36}" text-anchor="middle">DOF</text>')
        out.append(f'<text x="{x0 - 50}" y="{y0 + h / 2}" text-anchor="middle" '
                   f'transform="rotate(-90 {x0 - 50} {y0 + h / 2})">{ylabel}</text>')
        for i, (label, pts, dashed) in enumerate(series):
            pts = [(x, y) for x, y in pts if x > 0 and y and y > 0]
            if not pts:
                continue
            c = COLORS[i % len(COLORS)]
            d = " ".join(f"{px(x):.1f},{py(y):.1f}" for x, y in pts)
            dash = ' stroke-dasharray="6,4"' if dashed else ""
            out.append(f'<polyline points="{d}" fill="none" stroke="{c}" stroke-width="2"{dash}/>')
            for x, y in pts:
                if not dashed:
                    out.append(f'<circle cx="{px(x):.1f}" cy="{py(y):.1f}" r="3" fill="{c}"/>')
            ly = y0 + 14 + 16 * i
            out.append(f'<line x1="{x0 + 8}" y1="{ly - 4}" x2="{x0 + 28}" y2="{ly - 4}" stroke="{c}" stroke-width="2"{dash}/>')
            out.append(f'<text x="{x0 + 32}" y="{ly}">{label}</text>')
    out.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", default=os.environ.get("DASHPOT_BIN", os.path.join(ROOT, "target", "release", "dashpot")))
    ap.add_argument("--max-dof", type=int, default=1_100_000, help="stop before a model larger than this")
    ap.add_argument("--timeout", type=float, default=1200.0, help="seconds per stage")
    ap.add_argument("--keep", action="store_true", help="keep the work folder")
    args = ap.parse_args()
    if not os.path.exists(args.bin):
        sys.exit(f"{args.bin}: not found; run `cargo build --release` first or pass --bin")
    if not os.path.exists("/usr/bin/time"):
        sys.exit("/usr/bin/time not found (apt-get install -y time)")
    with open(os.path.join(ROOT, "models", "station_large.toml")) as f:
        base = f.read()
    if not re.search(r"^element_size = [\d.]+", base, re.M):
        sys.exit("station_large.toml has no `element_size = H` line")
    ctrl = os.path.join(ROOT, "models", "controllers", "station.toml")
    work = tempfile.mkdtemp(prefix="dashpot-scaling-")
    scen = os.path.join(work, "scenario.toml")
    with open(scen, "w") as f:
        f.write(SCENARIO)
    os.makedirs(RESULTS, exist_ok=True)
    rows = []
    dead = set()
    for h in SIZES:
        r = "1 per member" if h is None else f"{h} m"
        spec = os.path.join(work, f"station_h{h}.toml")
        line = "refine = 1" if h is None else f"element_size = {h}"
        with open(spec, "w") as f:
            f.write(re.sub(r"^element_size = [\d.]+", line, base, count=1, flags=re.M))
        row = {"element_size": r}
        cmds = {
            "info": ["info", spec, "--json", os.path.join(work, "info.json")],
            "modes": ["modes", spec, "--count", "20", "--json", os.path.join(work, "modes.json")],
            "certify": ["certify", spec, "--controller", ctrl, "--json", os.path.join(work, "certify.json")],
            "damped": ["modes", spec, "--controller", ctrl, "--damped", "--count", "20",
                       "--json", os.path.join(work, "damped.json")],
            "simulate": ["simulate", spec, "--controller", ctrl, "--scenario", scen, "-o", os.path.join(work, "run.mcap")],
        }
        for stage in STAGES:
            if stage in dead or (stage != "info" and row.get("dof", 0) > args.max_dof):
                continue
            ok, wall, peak, tail, stdout = timed([args.bin, "-q"] + cmds[stage], args.timeout)
            row[f"{stage}_s"] = wall if ok else None
            row[f"{stage}_mb"] = peak / 1e6 if (ok and peak) else None
            if not ok:
                row[f"{stage}_error"] = tail.splitlines()[-1] if tail else "failed"
                print(f"element size {r}: {stage} failed: {tail}", file=sys.stderr)
                dead.add(stage)
            if stage == "info" and ok:
                import json
                with open(os.path.join(work, "info.json")) as f:
                    row["dof"] = json.load(f)["summary"]["dofs"]
            if stage == "modes" and ok:
                import json
                with open(os.path.join(work, "modes.json")) as f:
                    m = json.load(f)
                flex = [x["frequency_hz"] for x in m.get("modes", []) if not x.get("rigid_body")]
                row["f1_hz"] = flex[0] if flex else None
                nl = re.search(r"nnz\(L\) = (\d+)", stdout)
                row["nnz_l"] = int(nl.group(1)) if nl else None
        if "dof" not in row:
            print(f"element size {r}: no DOF count; stopping", file=sys.stderr)
            break
        if row["dof"] > args.max_dof:
            break
        rows.append(row)
        print(f"element size {r:>12}  dof {row['dof']:8d}  " + "  ".join(
            f"{s} {row.get(s + '_s') or float('nan'):8.2f} s {row.get(s + '_mb') or float('nan'):8.0f} MB" for s in STAGES),
            file=sys.stderr)

    # CSV
    cols = ["element_size", "dof", "f1_hz", "nnz_l"] + [f"{s}_{u}" for s in STAGES for u in ("s", "mb")]
    with open(os.path.join(RESULTS, "scaling.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for row in rows:
            w.writerow(["" if row.get(c) is None else (f"{row[c]:.4g}" if isinstance(row[c], float) else row[c]) for c in cols])

    # fits over the sizes >= 1e4 DOF (asymptotic regime)
    fits = {}
    for s in STAGES:
        for u in ("s", "mb"):
            pts = [(row["dof"], row.get(f"{s}_{u}")) for row in rows if row["dof"] >= 1e4]
            fits[(s, u)] = fit(pts)

    # Markdown
    md = ["# CLI scaling against DOF", "",
          f"Machine: {machine()}. Measured {time.strftime('%Y-%m-%d')} with `python3 benches/scaling.py` "
          "(release build, `/usr/bin/time -v`: wall time and maximum resident set size of each command).",
          "Stations of the bundled large layout (models/station_large.toml) with longest frame element `element_size`; "
          "free-free; the bundled station controller (24 collocated ports at the wing roots); "
          "`damped` = 20 lowest damped closed-loop modes.", "",
          "| element size | DOF | f1 (Hz) | " + " | ".join(f"{s} s | {s} MB" for s in STAGES) + " |",
          "|---:|---:|---:|" + "---:|" * (2 * len(STAGES))]

    def fmt(x, p=2):
        return "—" if x is None else f"{x:.{p}f}"

    for row in rows:
        md.append(f"| {row['element_size']} | {row['dof']} | {fmt(row.get('f1_hz'), 4)} | " + " | ".join(
            f"{fmt(row.get(s + '_s'))} | {fmt(row.get(s + '_mb'), 0)}" for s in STAGES) + " |")
    md += ["", "Fitted exponents (time ∝ n^a, memory ∝ n^b, least squares in log–log over the sizes ≥ 10^4 DOF):", "",
           "| stage | a (time) | b (memory) |", "|---|---:|---:|"]
    for s in STAGES:
        a, b = fits[(s, "s")], fits[(s, "mb")]
        md.append(f"| {s} | {'—' if a is None else f'{a[1]:.2f}'} | {'—' if b is None else f'{b[1]:.2f}'} |")
    nl = fit([(row["dof"], row.get("nnz_l")) for row in rows])
    if nl:
        md += ["", f"Factor size of K − σM (AMD ordering, from `dashpot modes`): nnz(L) ≈ {nl[0]:.3g} · n^{nl[1]:.3f} "
               "over all sizes — the model `dashpot batch` uses to admit cases by memory "
               "(`[memory] nnz_l_coeff`, `nnz_l_exponent`)."]
    errors = [(row["element_size"], s, row[f"{s}_error"]) for row in rows for s in STAGES if f"{s}_error" in row]
    if errors:
        md += ["", "Stages that failed or timed out (not run at larger sizes):", ""]
        md += [f"- element size {r}, {s}: {e}" for r, s, e in errors]
    la = os.getloadavg()
    md += ["", f"Load average at the end of the run: {la[0]:.1f} / {la[1]:.1f} / {la[2]:.1f} (1/5/15 min) on "
           f"{os.cpu_count()} cores; above the core count means other jobs shared the machine and the times "
           "are upper bounds.", ""]
    with open(os.path.join(RESULTS, "scaling.md"), "w") as f:
        f.write("\n".join(md))

    loglog_svg([
        ("Wall time", "seconds", [(s, [(row["dof"], row.get(f"{s}_s")) for row in rows], False) for s in STAGES]),
        ("Peak memory", "MB", [(s, [(row["dof"], row.get(f"{s}_mb")) for row in rows], False) for s in STAGES]),
    ], os.path.join(RESULTS, "scaling.svg"))
    print(f"wrote {RESULTS}/scaling.md, scaling.csv, scaling.svg", file=sys.stderr)
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
