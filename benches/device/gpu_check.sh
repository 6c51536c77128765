#!/bin/sh
# Issue 5's and issue 13's GPU run, prepared to fit one short call on a lent machine
# (H100/H200), where nothing can be built (no network): it runs a release binary built and
# carried from here, and times every GPU row against the CPU backend in the same call.
#
#   here:   cargo build --release && cargo test --release --test gpu_fused --no-run &&
#           cp "$(ls -t target/release/deps/gpu_fused-* | grep -v '\.d$' | head -1)" \
#              target/release/gpu_fused
#   device: run(command="sh benches/device/gpu_check.sh", timeout_s=540,
#               carry=["target/release/swarmcover", "target/release/gpu_fused"])
#   check here first, tiny sizes on lavapipe (a minute):
#           QUICK=1 OUT=/tmp/gpu-check sh benches/device/gpu_check.sh
#
# If the device has no Vulkan loader (`ldconfig -p | grep libvulkan` prints nothing), fetch
# the loader packages into .gl/ as the device tool's README says and carry .gl as well: this
# script unpacks them. Results go to $OUT (the device tool brings them back):
#   nvidia-smi.txt, info.txt
#   gpu_fused.txt          the fused passes' exactness tests on the card (when the test binary
#                          is carried): the density and reduction fused into the first pass
#                          equal the separate passes bit for bit, and the CPU within tolerance
#   bench.md, bench.json   CPU and GPU (the fused step: exact labels with the reduction in
#                          their first pass), 1024^2 to 4096^2, N up to 1M; the JSON has every
#                          GPU row's submits, read-backs and bytes per step and per agent, and
#                          its grid passes and per-cell bytes
#   bench-separate.md      the GPU with the reduction as its own pass (`--separate-reduction`),
#                          to compare with bench.md's GPU rows
#   bench-cold.md          the GPU without the warm-started flood
#   bench-density.json, bench-density-separate.json  the GPU with a moving density (a
#                          growing ring, a new instant every step: `--time-step`) evaluated
#                          in the exact labelling's first pass, and by its own pass
#                          (`--separate-density`): ms per step, grid passes, bytes per cell
#   batch-B.md, batch-B.json  B = 1, 64, 1024 worlds x 16 agents on 128^2 in one batched
#                          call (the Python environments' step), both backends: world-steps/s
#   paper.txt              the paper run on each backend
#   geo-free.json, geo-rooms.json  issue 12's geodesic step on the `rooms` preset's floor plan
#                          and the same step without obstacles, both backends, 1024^2 and
#                          2048^2, N = 5 to 10^4 (last, under its own timeout: the Jacobi
#                          relaxation's iteration count grows with the grid)
set -u
BIN=${BIN:-target/release/swarmcover}
OUT=${OUT:-/tmp/swarmcover-device}
if [ "${QUICK:-0}" = 1 ]; then
    GRIDS=64,96; AGENTS=5,100; COLD_GRIDS=64; COLD_AGENTS=100; BATCHES="1 8"
    SEP_GRIDS=64,96; SEP_AGENTS=5,100; DENS_GRIDS=64,96; DENS_AGENTS=5,100; DENS_BUDGET=3
    BATCH_GRID=32; REPEATS=2; BUDGET=5; PAPER_GRID=32; PAPER_T=2
    GEO_GRIDS=64; GEO_AGENTS=5,100; GEO_TIMEOUT=60
else
    GRIDS=1024,2048,4096; AGENTS=5,32,1000,100000,1000000; COLD_GRIDS=1024,4096
    COLD_AGENTS=1000,100000,1000000; BATCHES="1 64 1024"; BATCH_GRID=128; REPEATS=5
    SEP_GRIDS=1024,4096; SEP_AGENTS=32,1000,1000000
    DENS_GRIDS=1024,4096; DENS_AGENTS=32,100000; DENS_BUDGET=5
    BUDGET=20; PAPER_GRID=256; PAPER_T=""
    GEO_GRIDS=1024,2048; GEO_AGENTS=5,100,1000,10000; GEO_TIMEOUT=150
fi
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
if [ -x "${FUSED_TEST:-target/release/gpu_fused}" ]; then
    SWARMCOVER_REQUIRE_GPU=1 timeout 120 "${FUSED_TEST:-target/release/gpu_fused}" \
        > "$OUT/gpu_fused.txt" 2>&1
    echo "gpu_fused tests: exit $?"; grep -E "^test |test result" "$OUT/gpu_fused.txt"
fi
"$BIN" bench --backend all --grid "$GRIDS" --agents "$AGENTS" --repeats "$REPEATS" \
    --budget "$BUDGET" --json > "$OUT/bench.json" 2> "$OUT/bench.err"
"$BIN" bench --backend all --grid "$GRIDS" --agents "$AGENTS" --repeats "$REPEATS" \
    --budget "$BUDGET" > "$OUT/bench.md" 2>> "$OUT/bench.err"
cat "$OUT/bench.md"
grep -E '"(backend|width|n|submits_per_step|readbacks_per_step|readback_bytes_per_agent|grid_passes_per_step|grid_bytes_per_cell)"' \
    "$OUT/bench.json" | tr -d ' \n' | sed 's/"backend"/\n"backend"/g'; echo
"$BIN" bench --backend gpu --grid "$SEP_GRIDS" --agents "$SEP_AGENTS" --repeats "$REPEATS" \
    --budget "$BUDGET" --separate-reduction > "$OUT/bench-separate.md" 2>> "$OUT/bench.err"
cat "$OUT/bench-separate.md"
"$BIN" bench --backend gpu --grid "$COLD_GRIDS" --agents "$COLD_AGENTS" --repeats "$REPEATS" \
    --budget "$BUDGET" --cold-flood > "$OUT/bench-cold.md" 2>> "$OUT/bench.err"
cat "$OUT/bench-cold.md"
MOVING="ring:cx=5,cy=5,r0=0.2,r1=4,t0=0,T=1000,sigma2=0.05,peak=1,floor=0.001"
for mode in density density-separate; do
    flag=""; [ "$mode" = density-separate ] && flag=--separate-density
    "$BIN" bench --backend gpu --grid "$DENS_GRIDS" --agents "$DENS_AGENTS" --repeats "$REPEATS" \
        --budget "$DENS_BUDGET" --density "$MOVING" --time-step 0.5 $flag --json \
        > "$OUT/bench-$mode.json" 2>> "$OUT/bench.err"
    echo "$mode:"
    grep -E '"(width|n|ms_per_step|grid_passes_per_step|grid_bytes_per_cell)"' \
        "$OUT/bench-$mode.json" | tr -d ' \n' | sed 's/"grid_bytes_per_cell"/\n&/g'; echo
done
for b in $BATCHES; do
    "$BIN" bench --backend all --grid "$BATCH_GRID" --agents 16 --batch "$b" \
        --density "gauss:cx=3,cy=6,sigma2=1,w=1 + uniform:value=0.01" \
        --repeats "$REPEATS" --budget "$BUDGET" --json > "$OUT/batch-$b.json" 2>> "$OUT/bench.err"
    "$BIN" bench --backend all --grid "$BATCH_GRID" --agents 16 --batch "$b" \
        --density "gauss:cx=3,cy=6,sigma2=1,w=1 + uniform:value=0.01" \
        --repeats "$REPEATS" --budget "$BUDGET" > "$OUT/batch-$b.md" 2>> "$OUT/bench.err"
    tail -n 2 "$OUT/batch-$b.md"
    grep -E '"(backend|world_steps_per_s|submits_per_step)"' "$OUT/batch-$b.json" | tr -d ' \n'; echo
done
for b in gpu cpu; do
    "$BIN" run --preset paper --grid "$PAPER_GRID" ${PAPER_T:+--duration "$PAPER_T"} \
        --backend "$b" --no-frames --quiet --force --out "/tmp/paper-$b" \
        | grep -E "paper:|wall time|steps/s"
done > "$OUT/paper.txt" 2>&1
cat "$OUT/paper.txt"
# The `rooms` preset's floor plan (benches/regenerate.py's ROOMS).
ROOMS="rect:x0=4.9,y0=0,x1=5.1,y1=2 + rect:x0=4.9,y0=3,x1=5.1,y1=7 + rect:x0=4.9,y0=8,x1=5.1,y1=10 + rect:x0=0,y0=4.9,x1=2,y1=5.1 + rect:x0=3,y0=4.9,x1=4.9,y1=5.1 + rect:x0=5.1,y0=4.9,x1=7,y1=5.1 + rect:x0=8,y0=4.9,x1=10,y1=5.1"
for map in free rooms; do
    set -- ; [ "$map" = rooms ] && set -- --obstacles "$ROOMS"
    timeout "$GEO_TIMEOUT" "$BIN" bench --backend all --grid "$GEO_GRIDS" --agents "$GEO_AGENTS" \
        --repeats "$REPEATS" --budget 10 "$@" --json > "$OUT/geo-$map.json" 2>> "$OUT/bench.err"
    echo "geodesic $map: exit $?"
    grep -E '"(backend|width|n|ms_per_step)"' "$OUT/geo-$map.json" | tr -d ' \n' \
        | sed 's/"backend"/\n"backend"/g'; echo
done
