# Sourced by the scipy comparison scripts (benches/compare_*scipy.sh) after
# they set MODEL and NAME (the work folder under the target directory):
# sets ROOT, TGT, WORK, VENV, SUFFIX, DASHPOT; installs numpy and scipy into a
# private venv under the target directory (scipy is a benchmark peer, never a
# dependency of dashpot); builds dashpot unless DASHPOT names a binary;
# exports the model's matrices to $WORK/mtx.
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
TGT=${CARGO_TARGET_DIR:-$ROOT/target}
WORK=$TGT/$NAME/$MODEL
VENV=$TGT/scipy-venv
SUFFIX=$([ "$MODEL" = station_medium ] && echo "" || echo "_$MODEL")
mkdir -p "$WORK" "$ROOT/benches/results"

if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet numpy scipy
fi
if [ -z "${DASHPOT:-}" ]; then   # DASHPOT=path/to/dashpot skips the build
  (cd "$ROOT" && cargo build --release --quiet --bin dashpot)
  DASHPOT=$TGT/release/dashpot
fi

"$DASHPOT" -q export "$ROOT/models/$MODEL.toml" --format mtx -o "$WORK/mtx"
