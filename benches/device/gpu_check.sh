#!/bin/sh
# Issue 5's GPU run, prepared to fit one short call on a lent machine (H100/H200), where
# nothing can be built (no network): it runs a release binary built and carried from here.
#
#   here:   cargo build --release
#   device: run(command="sh benches/device/gpu_check.sh", carry=["target/release/swarmcover"],
#               timeout_s=540)
#
# If the device has no Vulkan loader (`ldconfig -p | grep libvulkan` prints nothing), fetch
# the loader packages into .gl/ as the device tool's README says and carry .gl as well: this
# script unpacks them. Results go to $OUT (the device tool brings them back): nvidia-smi.txt,
# info.txt, bench.md (CPU and GPU, 1024^2 to 4096^2, N up to 1M), bench-cold.md (the GPU
# without the warm-started flood) and paper.txt (the paper run on each backend).
set -u
BIN=${BIN:-target/release/swarmcover}
OUT=${OUT:-/tmp/swarmcover-device}
mkdir -p "$OUT"
if [ -d .gl ]; then
    for f in .gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
fi
icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
[ -f "$icd" ] && export VK_DRIVER_FILES="$icd"
(nvidia-smi || echo "no nvidia-smi") > "$OUT/nvidia-smi.txt" 2>&1
"$BIN" info > "$OUT/info.txt" 2>&1 || { cat "$OUT/info.txt"; exit 1; }
cat "$OUT/info.txt"
"$BIN" bench --backend all --grid 1024,2048,4096 --agents 5,32,1000,100000,1000000 \
    --repeats 5 --budget 20 > "$OUT/bench.md" 2> "$OUT/bench.err"
cat "$OUT/bench.md"
"$BIN" bench --backend gpu --grid 1024,4096 --agents 1000,100000,1000000 --repeats 5 \
    --budget 20 --cold-flood > "$OUT/bench-cold.md" 2>> "$OUT/bench.err"
cat "$OUT/bench-cold.md"
for b in gpu cpu; do
    "$BIN" run --preset paper --grid 256 --backend "$b" --no-frames --quiet --force \
        --out "/tmp/paper-$b" | grep -E "paper:|wall time|steps/s"
done > "$OUT/paper.txt" 2>&1
cat "$OUT/paper.txt"
