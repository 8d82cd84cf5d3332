#!/usr/bin/env sh
# Regenerate the bundled sample recordings from their scenario files (deterministic: the same
# scenario and seed give the same messages). Run from the repository root.
set -eu
cd "$(dirname "$0")/.."
for scenario in recordings/scenarios/*.toml; do
    name=$(basename "$scenario" .toml)
    rm -rf "recordings/$name"
    replay sim "$scenario" --out recordings
done
du -sh recordings
