#!/usr/bin/env bash
# Starts one mocap-searcher process per part of the model on this host, in one command, and
# stops them all on Ctrl-C or SIGTERM. Arguments are passed to every searcher (e.g. --config FILE).
#   deploy/start-searchers.sh --config deploy/config/mocap.json
# On a cluster, run `mocap-searcher --config FILE --part a,b,c` on each host instead.
set -euo pipefail
bin=${MOCAP_BIN:-$(dirname "$(command -v mocap-searcher || echo "$0/../../build/bin/mocap-searcher")")}
mapfile -t parts < <("$bin/mocap-searcher" "$@" --list-parts)
pids=()
stop() { kill -TERM "${pids[@]}" 2>/dev/null || true; }
trap stop INT TERM
for part in "${parts[@]}"; do
  "$bin/mocap-searcher" "$@" --part "$part" &
  pids+=($!)
done
echo "started ${#pids[@]} searchers: ${parts[*]}" >&2
wait
