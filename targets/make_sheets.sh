#!/bin/sh
# Regenerates every ready sheet in this folder with the boresight command line.
# Run from the repository root:  sh targets/make_sheets.sh
# (set BORESIGHT to a built binary to skip `cargo run`, e.g. BORESIGHT=target/release/boresight).
set -eu
B=${BORESIGHT:-"cargo run --quiet --"}
sheet() { # family dot-radius-mm ids
    dir=targets/$1
    name=$1_r$2mm_$3_A4
    for ext in svg pdf; do
        $B targets print --family "$1" --ids "$3" --dot-radius-mm "$2" --page A4 -o "$dir/$name.$ext" --force
    done
}
sheet metashape12 2 1-161
sheet metashape12 4 1-60
sheet metashape12 8 1-12
sheet metashape14 2 1-110
sheet metashape14 4 1-30
sheet metashape16 3 1-56
sheet metashape20 4 1-30
sheet aicon12 3 1-63
sheet aicon14 3 1-63
for r in 2 4; do
    for ext in svg pdf; do
        $B targets print --family uncoded --dot-radius-mm $r --page A4 -o "targets/uncoded/uncoded_r${r}mm_A4.$ext" --force
    done
done
