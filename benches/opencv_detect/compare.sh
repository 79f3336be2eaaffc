#!/bin/sh
# Back-to-back whole-process comparison: boresight (benches/detect.rs --once) vs the OpenCV
# plain and accurate pipelines (opencv_detect.py), each under /usr/bin/time -v for wall time
# and peak RSS, user and system CPU time, alternating, N rounds (default 5). Run from the crate
# root (the load average is printed before each process):
#   sh benches/opencv_detect/compare.sh [N]
set -eu
N=${1:-5}
cargo bench --bench detect --no-run 2>/dev/null
BIN=$(ls -t target/release/deps/detect-* | grep -v '\.d$' | head -1)
IMG=target/bench-data/coded_real_tiled_6000x4000.jpg
[ -f "$IMG" ] || "$BIN" --make "$IMG" >/dev/null
echo "# $(date -u +%FT%TZ) nproc=$(nproc) $(lscpu | grep 'Model name' | sed 's/  */ /g')"
i=0
while [ "$i" -lt "$N" ]; do
  for who in boresight plain accurate; do
    echo "# uptime: $(uptime | sed 's/.*load average/load average/')"
    case $who in
      boresight) cmd="$BIN --once $IMG" ;;
      *) cmd="/usr/bin/python3 benches/opencv_detect/opencv_detect.py $IMG $who 1" ;;
    esac
    /usr/bin/time -v $cmd 2>/tmp/compare_time.$$ | tr '\n' ' '
    grep -E 'Elapsed \(wall|Maximum resident|User time|System time' /tmp/compare_time.$$ \
      | sed -e 's/.*(h:mm:ss or m:ss): /wall=/' -e 's/.*(kbytes): /maxrss_kb=/' \
            -e 's/.*User time (seconds): /user_s=/' -e 's/.*System time (seconds): /sys_s=/' \
      | tr '\n' ' '
    echo
  done
  i=$((i + 1))
done
rm -f /tmp/compare_time.$$
