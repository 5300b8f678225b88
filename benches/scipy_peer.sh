# Sourced by the scipy comparison scripts (benches/compare_*scipy.sh) after
# they set MODEL and NAME (the work folder under the target directory):
# sets ROOT, TGT, WORK, VENV, SUFFIX, DASHPOT; installs numpy and scipy into a
# private venv under the target directory (scipy is a benchmark peer, never a
# dependency of dashpot); builds dashpot unless DASHPOT names a binary;
# exports the model's matrices to $WORK/mtx; defines keep_history, which
# writes a run's results page with the earlier runs kept below it.
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
TGT=${CARGO_TARGET_DIR:-$ROOT/target}
WORK=$TGT/$NAME/$MODEL
VENV=$TGT/scipy-venv
SUFFIX=$([ "$MODEL" = station_medium ] && echo "" || echo "_$MODEL")
mkdir -p "$WORK" "$ROOT/benches/results"
# when, on what code and what machine this run was made (its section heading)
PEER_STAMP="$(date -u '+%Y-%m-%d %H:%M UTC'), commit $(git -C "$ROOT" describe --always --dirty 2>/dev/null || echo unknown), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//'), $(nproc) cores"

# keep_history NEW OUT: NEW is this run's page (a title line, a blank line,
# the run); OUT gets the title, "## $PEER_STAMP", the run, and then the
# earlier runs OUT held (everything below its own title), so a rerun never
# erases the measurements of earlier sessions. Written whole, then renamed.
keep_history() {
  local new=$1 out=$2 tmp
  tmp=$(mktemp "$out.XXXXXX")
  {
    head -n 1 "$new"
    echo
    echo "## $PEER_STAMP"
    tail -n +2 "$new"
    if [ -f "$out" ]; then
      echo
      tail -n +3 "$out"
    fi
  } >"$tmp"
  mv "$tmp" "$out"
}

if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet numpy scipy
fi
if [ -z "${DASHPOT:-}" ]; then   # DASHPOT=path/to/dashpot skips the build
  (cd "$ROOT" && cargo build --release --quiet --bin dashpot)
  DASHPOT=$TGT/release/dashpot
fi

"$DASHPOT" -q export "$ROOT/models/$MODEL.toml" --format mtx -o "$WORK/mtx"
