#!/usr/bin/env bash
# dashpot frf (direct) vs scipy.sparse.linalg.splu per frequency on the same
# K, M, D: 200 log-spaced frequencies (0.01–10 Hz) of a bundled station,
# 3 inputs × 3 outputs, both measured in one run on this machine.
#
#   benches/compare_frf_scipy.sh [station_medium|station_small|...]
#       (POINTS=200, SUBSET=2 for the MMD-ordering peer, DASHPOT=binary)
#
# What a user would otherwise write: form P(jω) = K − ω²M + jωD as a complex
# CSC matrix, factor it with SuperLU (`splu`, its default COLAMD ordering),
# solve for the three unit loads, read the three outputs; once per
# frequency. SuperLU is sequential, so dashpot is timed on 1 thread and on
# 2 (its default). scipy with the symmetric-friendly ordering
# (`permc_spec="MMD_AT_PLUS_A"`) is timed on the first SUBSET frequencies.
# The responses are compared where dashpot's own error estimate says they
# are determined (estimate < 1e-3). scipy is a benchmark peer only,
# pip-installed into a private venv under the target directory.
# Writes benches/results/frf_scipy.md (station_medium) or
# benches/results/frf_scipy_MODEL.md: this run on top, under a heading with
# the date, commit and CPU, and the earlier runs kept below it.
set -euo pipefail
MODEL=${1:-station_medium}
POINTS=${POINTS:-200}
SUBSET=${SUBSET:-2}
NAME=scipy-compare-frf
# shellcheck source=benches/scipy_peer.sh
source "$(dirname "$0")/scipy_peer.sh"
OUT=$ROOT/benches/results/frf_scipy$SUFFIX.md
# three channels by node number (the same DOFs for both tools)
CH=(4:uz 1000:uz 9000:uy)
ARGS=()
for c in "${CH[@]}"; do ARGS+=(--input "$c" --output "$c"); done

run_dashpot() {  # threads, json
  local t0 t1
  t0=$(date +%s.%N)
  RAYON_NUM_THREADS=$1 "$DASHPOT" -q frf "$ROOT/models/$MODEL.toml" "${ARGS[@]}" \
    --from 0.01 --to 10 --points "$POINTS" --json "$2" >/dev/null
  t1=$(date +%s.%N)
  echo "$t1 - $t0" | bc
}
WALL2=$(run_dashpot 2 "$WORK/dashpot-2.json")
WALL1=$(run_dashpot 1 "$WORK/dashpot-1.json")

cat >"$WORK/splu.py" <<'PY'
import json, sys, time
import numpy as np, scipy
import scipy.io, scipy.sparse.linalg as sla
work, subset = sys.argv[1], int(sys.argv[2])
chans = sys.argv[3:]
d = json.load(open(f"{work}/dashpot-2.json"))
dofs = {}
for line in open(f"{work}/mtx/dofs.csv").read().splitlines()[1:]:
    i, node, dr = line.split(",")[:3]
    dofs[(node, dr)] = int(i)
idx = [dofs[tuple(c.split(":"))] for c in chans]
t0 = time.perf_counter()
K = scipy.io.mmread(f"{work}/mtx/K.mtx").tocsc()
M = scipy.io.mmread(f"{work}/mtx/M.mtx").tocsc()
D = scipy.io.mmread(f"{work}/mtx/D.mtx").tocsc()
t_read = time.perf_counter() - t0
n = K.shape[0]
B = np.zeros((n, len(idx)), dtype=complex)
for c, i in enumerate(idx):
    B[i, c] = 1.0
omegas = 2 * np.pi * np.array(d["frequency_hz"])

def sweep(ws, **kw):
    H, t_fact, t0 = [], 0.0, time.perf_counter()
    for w in ws:
        P = (K - w * w * M + 1j * w * D).tocsc()
        t1 = time.perf_counter()
        lu = sla.splu(P, **kw)
        t_fact += time.perf_counter() - t1
        X = lu.solve(B)
        H.append(X[idx, :])          # H[f][o, i]
    return np.array(H), time.perf_counter() - t0, t_fact

H, t_all, t_fact = sweep(omegas)
_, t_mmd, t_fact_mmd = sweep(omegas[:subset], permc_spec="MMD_AT_PLUS_A")
# dashpot's values[f][o][i] = [re, im]
Hd = np.array(d["direct"]["values"])
Hd = Hd[..., 0] + 1j * Hd[..., 1]
est = np.array(d["direct"]["info"]["error_estimate"])
peak = np.abs(H).max(axis=(1, 2))
rel = np.abs(Hd - H).max(axis=(1, 2)) / peak
good = est < 1e-3
print(json.dumps({
    "scipy": scipy.__version__, "read_s": t_read, "points": len(omegas),
    "colamd_s": t_all, "colamd_factor_s": t_fact,
    "mmd_subset": subset, "mmd_s": t_mmd, "mmd_factor_s": t_fact_mmd,
    "determined": int(good.sum()),
    "max_rel_diff_determined": float(rel[good].max()) if good.any() else None,
    "median_rel_diff_all": float(np.median(rel)),
}))
PY
RES=$("$VENV/bin/python" "$WORK/splu.py" "$WORK" "$SUBSET" "${CH[@]}")
echo "$RES"

"$VENV/bin/python" - "$WORK" "$RES" "$WALL1" "$WALL2" "$MODEL" "$WORK/page.md" <<'PY'
import json, sys, os, datetime
work, res, wall1, wall2, model, page = sys.argv[1:]
r = json.loads(res)
d1 = json.load(open(f"{work}/dashpot-1.json"))["direct"]["info"]
d2 = json.load(open(f"{work}/dashpot-2.json"))["direct"]["info"]
pts = r["points"]
per = lambda s, k: s / k
load = open("/proc/loadavg").read().split()[:3]
cpu = [l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")][0]
lines = [
    f"# dashpot frf vs scipy splu, {model}: {pts} frequencies x 3 inputs x 3 outputs",
    "",
    f"{datetime.datetime.utcnow():%Y-%m-%d %H:%M} UTC, {cpu}, {os.cpu_count()} cores, load {' '.join(load)}; scipy {r['scipy']}; `benches/compare_frf_scipy.sh`.",
    "",
    "| run | total | per frequency | vs scipy (COLAMD) |",
    "|---|---:|---:|---:|",
    f"| scipy `splu` (COLAMD, its default), form P + factor + solve | {r['colamd_s']:.1f} s (factor {r['colamd_factor_s']:.1f} s) | {per(r['colamd_s'], pts)*1e3:.0f} ms | 1 |",
    f"| scipy `splu(permc_spec=\"MMD_AT_PLUS_A\")`, first {r['mmd_subset']} frequencies | {r['mmd_s']:.2f} s (factor {r['mmd_factor_s']:.2f} s) | {per(r['mmd_s'], r['mmd_subset'])*1e3:.0f} ms | {per(r['colamd_s'], pts)/per(r['mmd_s'], r['mmd_subset']):.2f}x |",
    f"| dashpot `frf` direct, 1 thread (reported / wall) | {d1['seconds']:.2f} s / {float(wall1):.2f} s | {d1['seconds']/pts*1e3:.0f} ms | **{r['colamd_s']/d1['seconds']:.1f}x** |",
    f"| dashpot `frf` direct, 2 threads (reported / wall) | {d2['seconds']:.2f} s / {float(wall2):.2f} s | {d2['seconds']/pts*1e3:.0f} ms | **{r['colamd_s']/d2['seconds']:.1f}x** |",
    "",
    f"dashpot's times include its ordering and symbolic analysis and the per-point refinement estimate; the wall time adds reading the model and assembly. scipy's exclude reading the matrices ({r['read_s']:.1f} s).",
    f"Agreement: at the {r['determined']} of {pts} frequencies where dashpot's estimate is below 1e-3, max |H_dashpot - H_scipy| / max |H_scipy| = {r['max_rel_diff_determined']:.1e}; median over all points {r['median_rel_diff_all']:.1e}.",
]
open(page, "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
keep_history "$WORK/page.md" "$OUT"
