#!/usr/bin/env bash
# The example programs refuse bad options with one clear line and a non-zero exit, as hetnet
# does. Usage: example_errors.sh SECTIONS LINKS SAMPLE_ARCHIVE [NODE_CLASSIFICATION YOUR_OWN_GNN MINIBATCH_GNN]
set -u
sections="$1"
links="$2"
sample="$3"
source "$(dirname "$0")/cli_lib.sh"
for prog in "$sections" "$links"; do
    expect_error "'-1' is not a whole number from 0" "$prog" "$sample" --seed -1
    expect_error "--threads: Value 100000 not in range 1 to 256" "$prog" "$sample" --threads 100000
    expect_error "--threads: '0x2' is not a whole number in decimal digits" "$prog" "$sample" --threads 0x2
    expect_error "archive: File does not exist" "$prog" "$tmp/no-such-archive"
done
expect_error "--epochs: Value 5x not in range" "$sections" "$sample" --epochs 5x
expect_error "--min-gain: 'nan' is not a finite number" "$sections" "$sample" --min-gain nan
expect_error "--steps: Value 0 not in range" "$links" "$sample" --steps 0
# the graph examples take no options (node classification: the layer), and say so
if [ $# -ge 6 ]; then
    expect_error "layer: gcn not in {hetgat,hgt}" "$4" gcn
    expect_error "The following arguments were not expected: 5x --epochs" "$5" --epochs 5x
    expect_error "The following arguments were not expected: 5x --epochs" "$6" --epochs 5x
fi
if [ "$fails" -eq 0 ]; then echo "all example error checks passed"; fi
exit "$fails"
