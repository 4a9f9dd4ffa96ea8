#!/usr/bin/env bash
# A GPU machine's check of clothlab (docs/performance.md, GPU section): every command on --arch gpu against the
# CPU, the drape at 128², 256², 512², the full render at 1920x1080 and the fit of a 512²x81 stack. Meant to
# finish in under 8 minutes on one GPU with a warm pip install; prints one line per run and writes
# $OUT/gpu_check.tsv (command, arch, wall seconds, exit code) and the outputs under $OUT.
#   usage: app/bench/gpu_check.sh [OUT]          (CLOTHLAB: the clothlab to run, default: clothlab on PATH)
set -u
OUT=${1:-out/gpu_check}
CL=${CLOTHLAB:-clothlab}
mkdir -p "$OUT"
TSV="$OUT/gpu_check.tsv"
printf 'name\tarch\tseconds\trc\n' > "$TSV"

run() {   # run NAME ARCH ARGS...: time one command, keep its log
    local name=$1 arch=$2; shift 2
    local t0 t1 rc
    t0=$(date +%s.%N)
    timeout 300 "$CL" "$@" --arch "$arch" > "$OUT/$name-$arch.log" 2>&1
    rc=$?
    t1=$(date +%s.%N)
    printf '%s\t%s\t%.2f\t%d\n' "$name" "$arch" "$(echo "$t1 - $t0" | bc)" "$rc" | tee -a "$TSV"
}

# the stack for the fit: a 512² wool BTF with the Bonn 81 lights (synthesised on the CPU)
[ -f "$OUT/stack/UBO_WOOL512.zip" ] || "$CL" synth wool --size 512 --lights bonn81 --out "$OUT/stack" > "$OUT/synth.log" 2>&1

# the GPU runs everything; the CPU only what the agreement checks compare (and the drape 128² for a speed ratio)
for arch in gpu cpu; do
    sizes="128 256 512"
    [ "$arch" = cpu ] && sizes="128"
    for n in $sizes; do
        run "simulate-drape-$n" "$arch" simulate --scene drape --res "$n" --seconds 2 --out "$OUT/sim-$n-$arch"
    done
    for s in hang tear terrain wind; do
        run "simulate-$s" "$arch" simulate --scene "$s" --seconds 0.5 --out "$OUT/sim-$s-$arch"
    done
    [ "$arch" = gpu ] && run render-drape-1080p "$arch" render --scene drape --width 1920 --height 1080 --frames 120 \
        --out "$OUT/frames-$arch/"
    run render-drape-frame "$arch" render --scene drape --width 320 --height 180 --frames 1 --out "$OUT/drape-$arch.png"
    run fit-512-thesis "$arch" fit "$OUT/stack/UBO_WOOL512.zip" --method thesis --no-figures --out "$OUT/fit-thesis-$arch"
    run fit-512-robust "$arch" fit "$OUT/stack/UBO_WOOL512.zip" --method robust --no-figures --out "$OUT/fit-robust-$arch"
done
# agreement with the CPU (the figures tests/test_gpu_backends.py asserts on lavapipe)
python3 - "$OUT" <<'PY'
import sys
from pathlib import Path
import numpy as np
from PIL import Image
out = Path(sys.argv[1])
for n in (128, 256, 512):
    a, b = (out / f"sim-{n}-{x}" / "positions.npy" for x in ("cpu", "gpu"))
    if a.exists() and b.exists():
        print(f"simulate drape {n}: mean |dx| = {np.linalg.norm(np.load(a) - np.load(b), axis=-1).mean():.2e} m")
a, b = out / "drape-cpu.png", out / "drape-gpu.png"
if a.exists() and b.exists():
    d = np.abs(np.asarray(Image.open(a), int) - np.asarray(Image.open(b), int)).max(2)
    print(f"render drape: {100 * (d > 16).mean():.2f} % of pixels off by > 16/255")
for m in ("thesis", "robust"):
    a, b = (out / f"fit-{m}-{x}" / "normal.npy" for x in ("cpu", "gpu"))
    if a.exists() and b.exists():
        na, nb = np.load(a), np.load(b)
        na /= np.linalg.norm(na, axis=-1, keepdims=True)
        nb /= np.linalg.norm(nb, axis=-1, keepdims=True)
        print(f"fit {m}: mean normal difference {np.degrees(np.arccos(np.clip((na * nb).sum(-1), -1, 1))).mean():.4f} deg")
PY
