#!/usr/bin/env bash
# Soak: the whole pipeline for 10 minutes at 240 Hz on the built-in subject, with a random
# searcher killed (SIGKILL) every 20 s and restarted after 1 s, then the same with SIGSTOP /
# SIGCONT. Prints frames offered, published, complete, partial, lost and the worst latency.
#   bench/soak.sh [seconds per run (default 600)] [bin dir (default build/bin)]
# MOCAP_SOAK_MODES="kill" runs only the kill soak.
set -euo pipefail
duration=${1:-600}
bin=${2:-build/bin}
for mode in ${MOCAP_SOAK_MODES:-kill stop}; do
  case $mode in
    kill) what="killed (SIGKILL) and restarted" ;;
    *) what="frozen (SIGSTOP) and resumed" ;;
  esac
  echo "== soak: ${duration} s at 240 Hz, a searcher ${what} every 20 s, down for 1 s"
  "$bin/mocap" run --duration "$duration" --rate 240 --loop --fault-every 20 --fault-ms 1000 \
    --fault-mode "$mode" --quiet --json |
    python3 -c '
import json, sys
d = json.load(sys.stdin)
keys = ["frames_offered", "frames_published", "frames_complete", "frames_partial", "frames_lost",
        "frames_skipped_stale",
        "faults_injected", "accuracy", "wrong_rate", "latency_us_p50", "latency_us_p99",
        "latency_us_max", "rss_start", "rss_end"]
print(json.dumps({k: d[k] for k in keys}, indent=1))
'
done
