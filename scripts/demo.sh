#!/usr/bin/env bash
# The main job on built-in data: installs what is missing, builds, writes the synthetic subject
# and its model, then labels it frame by frame with live progress and prints the summary; then
# does the same on the shipped Hamner running trial, calibrated as a lab would.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/deps.sh
bash scripts/build.sh
mocap=build/bin/mocap
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo
echo "== built-in subject: 48 markers on 11 parts, walking and turning, 20 % occluded, 5 ghosts"
$mocap synth --frames 2400 --seed 7 -o "$out/synth.c3d" --model-out "$out/synth.model.json"
$mocap eval --model "$out/synth.model.json" --trial "$out/synth.c3d" --occlude 0.2 --ghosts 5 \
  --noise-mm 1 --seed 7 --progress
echo
echo "== Hamner running trial (OpenSim), calibrated on the static trial + the first 2 s"
$mocap calibrate --trial data/hamner_static.trc --trial data/hamner_running.trc@0:119 \
  --parts models/hamner41.parts.json -o "$out/hamner.model.json"
$mocap eval --model "$out/hamner.model.json" --trial data/hamner_running.trc --frames 120:599 --progress
