#!/usr/bin/env bash
# dashpot vs scipy.sparse.linalg.eigsh (ARPACK shift-invert, SuperLU) on the
# same K, M: the 20 lowest modes of a bundled station, both measured in one
# run on this machine (wall time and peak RSS from /usr/bin/time -v; the
# solve time each tool reports itself; medians of REPS runs).
#
#   benches/compare_scipy.sh [station_medium|station_small|...]   (REPS=3, DASHPOT=binary)
#
# K and M reach scipy through `dashpot export --format mtx`; scipy gets the
# shift dashpot's Lanczos ran at (after its shift placement), so both solve
# the same shift-invert problem. scipy is a benchmark peer only: it is
# pip-installed into a private venv under the target directory, never a
# dependency of dashpot. Writes benches/results/modal_scipy.{md,json}
# (station_medium) or benches/results/modal_scipy_MODEL.{md,json}: the .md
# gains this run on top, under a heading with the date, commit and CPU, and
# keeps the earlier runs below; the .json holds this run only.
set -euo pipefail
MODEL=${1:-station_medium}
REPS=${REPS:-3}
NAME=scipy-compare
# shellcheck source=benches/scipy_peer.sh
source "$(dirname "$0")/scipy_peer.sh"
OUT=$ROOT/benches/results/modal_scipy$SUFFIX

if [ ! -x /usr/bin/time ]; then
  echo "GNU time (/usr/bin/time) is needed for peak memory: apt-get install time" >&2
  exit 1
fi

cat >"$WORK/eigsh.py" <<'PY'
import json, sys, time
import numpy as np, scipy
import scipy.io, scipy.sparse.linalg as sla
work, rep = sys.argv[1], sys.argv[2]
d = json.load(open(f"{work}/dashpot-1.json"))
sigma = d["info"]["above_eigenvalue"]       # the shift dashpot's Lanczos used
t0 = time.perf_counter()
K = scipy.io.mmread(f"{work}/mtx/K.mtx").tocsc()
M = scipy.io.mmread(f"{work}/mtx/M.mtx").tocsc()
t1 = time.perf_counter()
vals = sla.eigsh(K, k=20, M=M, sigma=sigma, which="LM", return_eigenvectors=True)[0]
t2 = time.perf_counter()
# the same solve again, split: SuperLU of K - sigma M alone, then eigsh with
# that factorization as OPinv, its solves counted and timed (what is left
# is ARPACK itself and the M products)
t3 = time.perf_counter()
A = (K - sigma * M).tocsc()
lu = sla.splu(A)
t4 = time.perf_counter()
solves = [0, 0.0]
def opinv(x):
    s = time.perf_counter()
    y = lu.solve(np.asarray(x).ravel())
    solves[0] += 1
    solves[1] += time.perf_counter() - s
    return y
OP = sla.LinearOperator(K.shape, matvec=opinv, dtype=float)
vals2 = sla.eigsh(K, k=20, M=M, sigma=sigma, which="LM", OPinv=OP, return_eigenvectors=True)[0]
t5 = time.perf_counter()
split = {"form_and_splu_s": t4 - t3, "nnz_lu": int(lu.L.nnz + lu.U.nnz),
         "solves": solves[0], "solves_s": solves[1],
         "arpack_rest_s": (t5 - t4) - solves[1], "total_s": t5 - t3}
json.dump({"read_s": t1 - t0, "eigsh_s": t2 - t1, "sigma": sigma, "split": split,
           "eigenvalues": sorted(float(v) for v in vals), "n": int(K.shape[0]),
           "scipy": scipy.__version__, "numpy": np.__version__},
          open(f"{work}/scipy-{rep}.json", "w"))
PY
# alternate the two tools, so both see the same (shared, varying) load
for r in $(seq 1 "$REPS"); do
  uptime >"$WORK/dashpot-$r.load"
  /usr/bin/time -v -o "$WORK/dashpot-$r.time" \
    "$DASHPOT" -q modes "$ROOT/models/$MODEL.toml" --count 20 --json "$WORK/dashpot-$r.json" >"$WORK/dashpot-$r.txt"
  uptime >"$WORK/scipy-$r.load"
  /usr/bin/time -v -o "$WORK/scipy-$r.time" "$VENV/bin/python" "$WORK/eigsh.py" "$WORK" "$r"
done

"$VENV/bin/python" - "$WORK" "$REPS" "$OUT" "$MODEL" "$WORK/page.md" <<'PY'
import json, re, statistics, sys
w, reps, out, model, page = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]
def tv(f):
    t = open(f).read()
    wall = t.split("Elapsed (wall clock) time (h:mm:ss or m:ss): ")[1].split()[0].split(":")
    sec = sum(float(x) * 60 ** i for i, x in enumerate(reversed(wall)))
    rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", t).group(1)) / 1024 ** 2
    return sec, rss
def load(f):
    return float(open(f).read().split("load average:")[1].split(",")[0])
med = statistics.median
D = [json.load(open(f"{w}/dashpot-{r}.json")) for r in range(1, reps + 1)]
S = [json.load(open(f"{w}/scipy-{r}.json")) for r in range(1, reps + 1)]
dt = [tv(f"{w}/dashpot-{r}.time") for r in range(1, reps + 1)]
st = [tv(f"{w}/scipy-{r}.time") for r in range(1, reps + 1)]
loads = [load(f"{w}/{k}-{r}.load") for k in ("dashpot", "scipy") for r in range(1, reps + 1)]
d = D[0]
ours = [m["eigenvalue"] for m in d["modes"]][:20]
theirs = S[0]["eigenvalues"]
rigid = d["rigid_body_modes"]
first = ours[rigid] if rigid < len(ours) else max(abs(x) for x in ours)
# zero modes are rounding noise in both: compare them against the first
# flexible eigenvalue, the flexible ones relative to themselves
diff = max(abs(a - b) / abs(a) for a, b in list(zip(ours, theirs))[rigid:])
zero_diff = max([abs(a - b) / first for a, b in list(zip(ours, theirs))[:rigid]] or [0.0])
solver = d["info"]["solver"]
res = {
    "model": model, "n": S[0]["n"], "modes": 20, "reps": reps,
    "sigma": S[0]["sigma"],
    "dashpot": {"solve_s": med(x["info"]["solver"]["time"]["total"] for x in D),
                "process_wall_s": med(x for x, _ in dt), "peak_rss_gb": max(x for _, x in dt),
                "time_split_s": solver["time"], "factorizations": solver["factorizations"],
                "nnz_l": solver["nnz_l"], "flops_per_factorization": solver["flops"],
                "completeness": d["completeness"]},
    "scipy": {"eigsh_s": med(x["eigsh_s"] for x in S), "read_mtx_s": med(x["read_s"] for x in S),
              # the process also ran the instrumented second eigsh: not counted
              "process_wall_s": med(x - s["split"]["total_s"] for (x, _), s in zip(st, S)),
              "peak_rss_gb": max(x for _, x in st),
              "version": S[0]["scipy"], "numpy": S[0]["numpy"],
              "split": {key: med(x["split"][key] for x in S) for key in S[0]["split"]}},
    "load_average_1min": {"min": min(loads), "max": max(loads)},
    "max_relative_eigenvalue_difference_flexible": diff,
    "max_zero_mode_difference_over_first_flexible": zero_diff,
}
res["speedup_solve"] = res["scipy"]["eigsh_s"] / res["dashpot"]["solve_s"]
res["speedup_process"] = res["scipy"]["process_wall_s"] / res["dashpot"]["process_wall_s"]
json.dump(res, open(out + ".json", "w"), indent=2)
dp, sp = res["dashpot"], res["scipy"]
md = f"""# dashpot modes vs scipy eigsh: {model}, n = {res['n']}, 20 lowest modes

Same machine, one run of this script (medians of {reps}, the two tools
alternating run by run); load average
(1 min) {min(loads):.1f}–{max(loads):.1f} during the runs. Both solve the
shift-invert problem at the same σ = {res['sigma']:.4e} (the shift dashpot's
Lanczos used after its shift placement). scipy {sp['version']}, numpy {sp['numpy']}.

| | solve [s] | process wall [s] | peak RSS [GiB] |
|---|---:|---:|---:|
| dashpot modes | {dp['solve_s']:.2f} | {dp['process_wall_s']:.2f} | {dp['peak_rss_gb']:.2f} |
| scipy eigsh (ARPACK + SuperLU) | {sp['eigsh_s']:.2f} | {sp['process_wall_s']:.2f} | {sp['peak_rss_gb']:.2f} |

- speed-up, solve: **{res['speedup_solve']:.1f}×**; whole process: {res['speedup_process']:.1f}×
  (dashpot's process includes model generation and assembly; scipy's includes
  reading the .mtx files, {sp['read_mtx_s']:.2f} s, and excludes the instrumented
  second eigsh below).
- dashpot solve split: ordering {dp['time_split_s']['ordering']:.2f} s, factorization
  {dp['time_split_s']['factorization']:.2f} s ({dp['factorizations']} factorizations),
  solves {dp['time_split_s']['solves']:.2f} s, orthogonalization {dp['time_split_s']['orthogonalization']:.2f} s;
  nnz(L) = {dp['nnz_l']}.
- scipy split (a second, instrumented eigsh per run, medians): forming
  K − σM and SuperLU {sp['split']['form_and_splu_s']:.2f} s (nnz(L+U) = {sp['split']['nnz_lu']:.0f}),
  {sp['split']['solves']:.0f} solves {sp['split']['solves_s']:.2f} s, ARPACK and M products
  {sp['split']['arpack_rest_s']:.2f} s (total {sp['split']['total_s']:.2f} s).
- completeness (dashpot): found {dp['completeness']['found']} of {dp['completeness']['expected']}
  below λ = {dp['completeness']['below_eigenvalue']:.6e}; scipy gives no such proof.
- largest relative eigenvalue difference of the flexible modes: {diff:.1e};
  zero modes (rounding noise in both) differ by {zero_diff:.1e} of the first
  flexible eigenvalue.
"""
open(page, "w").write(md)
print(md)
PY
keep_history "$WORK/page.md" "$OUT.md"
