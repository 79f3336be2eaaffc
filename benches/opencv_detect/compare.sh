#!/bin/sh
# Back-to-back whole-process comparison: boresight vs the OpenCV plain and accurate pipelines
# (opencv_detect.py), each under /usr/bin/time -v for wall time and peak RSS, user and system
# CPU time, alternating, N rounds (default 5), on three 24-MP frames:
#   real: the real 3000x2000 photo tiled 2x2 as a JPEG (benches/detect.rs --once: aicon14,
#         dots >= 2.5 px, contrast 8);
#   sim:  the simulated terrestrial cage with every hazard, seed 21, 6000x4000 PNG
#         (benches/peeracc_scenes.rs --write; timed by peeracc_scenes --time IMAGE 1 with the
#         CLI's default options: metashape12, dots 3-80 px, contrast 12);
#   dense: the frame, ~150 coded targets: a denser simulated target field (every cage
#         target doubled, 248 targets, 150 coded unoccluded in view), same hazards, seed 21,
#         6000x4000 PNG (peeracc_scenes --write; timed like sim).
# Run from the crate root (the load average is printed before each process):
#   sh benches/opencv_detect/compare.sh [N] [FRAMES]      (FRAMES: "real sim dense" by default)
set -eu
N=${1:-5}
FRAMES=${2:-real sim dense}
cargo bench --bench detect --bench peeracc_scenes --no-run 2>/dev/null
BIN=$(ls -t target/release/deps/detect-* | grep -v '\.d$' | head -1)
SIMBIN=$(ls -t target/release/deps/peeracc_scenes-* | grep -v '\.d$' | head -1)
IMG=target/bench-data/coded_real_tiled_6000x4000.jpg
SIM=target/bench-data/sim/big24mp_s21_i0.png
DENSE=target/bench-data/sim/dense24mp_s21_i0.png
echo "# $(date -u +%FT%TZ) nproc=$(nproc) $(lscpu | grep 'Model name' | sed 's/  */ /g')"
for frame in $FRAMES; do
  case $frame in
    real) [ -f "$IMG" ] || "$BIN" --make "$IMG" >/dev/null; F=$IMG; OURS="$BIN --once $IMG" ;;
    sim) [ -f "$SIM" ] || "$SIMBIN" --write target/bench-data/sim 21 >/dev/null
      F=$SIM; OURS="$SIMBIN --time $SIM 1" ;;
    dense) [ -f "$DENSE" ] || "$SIMBIN" --write target/bench-data/sim 21 >/dev/null
      F=$DENSE; OURS="$SIMBIN --time $DENSE 1" ;;
    *) echo "unknown frame $frame (real, sim, dense)" >&2; exit 2 ;;
  esac
  echo "# frame $frame: $F"
  i=0
  while [ "$i" -lt "$N" ]; do
    for who in boresight plain accurate; do
      echo "# uptime: $(uptime | sed 's/.*load average/load average/')"
      case $who in
        boresight) cmd=$OURS ;;
        *) cmd="/usr/bin/python3 benches/opencv_detect/opencv_detect.py $F $who 1" ;;
      esac
      /usr/bin/time -v $cmd 2>/tmp/compare_time.$$ | tr '\n' ' '
      grep -E 'Elapsed \(wall|Maximum resident|User time|System time' /tmp/compare_time.$$ \
        | sed -e 's/.*(h:mm:ss or m:ss): /wall=/' -e 's/.*(kbytes): /maxrss_kb=/' \
              -e 's/.*User time (seconds): /user_s=/' -e 's/.*System time (seconds): /sys_s=/' \
        | tr '\n' ' '
      echo "frame=$frame"
    done
    i=$((i + 1))
  done
done
rm -f /tmp/compare_time.$$
