#!/usr/bin/env bash
# PNG figures from benchmark JSON, with gnuplot (Debian: gnuplot-nox, installed when missing).
#
#   bench/plots/plot.sh scaling [--stat mean|p50|cpu] SCALING.json [OUT_DIR]
#       SCALING.json is `bench_scaling --json`; writes OUT_DIR/scaling_<mode>.png per run (crowd,
#       clutter): log-log time per frame against markers, the whole frame and each stage, the
#       fitted growth exponent in the legend; wall-clock means (default), medians, or CPU times
#       (what a busy shared machine does not inflate).
#   bench/plots/plot.sh latency [-o OUT.png] [--per-decade N] [--title T] FILE.json [FILE ...]
#       each FILE is {"latency_us": [...], "label": "..."}; the histograms are overlaid: share of
#       frames per bin, bins of equal width on a log latency axis (N a decade, default 20), so
#       that runs microseconds and milliseconds apart compare on one plot; count, p50, p99 and
#       max in the legend. Default OUT_DIR/latency.png.
#
# OUT_DIR defaults to docs/images under the repository root.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "${here}/../.." && pwd)
out_dir="${root}/docs/images"

usage() {
  sed -n '2,14p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'
  exit 2
}

need() {
  local tool=$1 package=$2
  if ! command -v "${tool}" >/dev/null 2>&1; then
    echo "plot.sh: installing ${package}" >&2
    if [[ $(id -u) -eq 0 ]]; then
      apt-get install -y "${package}" >&2 || { apt-get update >&2 && apt-get install -y "${package}" >&2; }
    else
      sudo apt-get install -y "${package}" >&2
    fi
  fi
}

scaling() {
  local stat=mean
  if [[ ${1:-} == --stat ]]; then
    stat=$2
    shift 2
  fi
  [[ ${stat} == mean || ${stat} == p50 || ${stat} == cpu ]] || usage
  [[ $# -ge 1 ]] || usage
  local json=$1
  [[ $# -eq 2 ]] && out_dir=$2
  [[ -f ${json} ]] || { echo "plot.sh: ${json}: no such file" >&2; exit 1; }
  mkdir -p "${out_dir}"
  local tmp
  tmp=$(mktemp -d)
  trap 'rm -rf "${tmp}"' RETURN
  local runs
  runs=$(jq '.runs | length' "${json}")
  local i
  for ((i = 0; i < runs; ++i)); do
    local mode data png
    mode=$(jq -r ".runs[${i}].mode" "${json}")
    data="${tmp}/${mode}.dat"
    png="${out_dir}/scaling_${mode}.png"
    # markers frame table search select (means, us), one row per crowd size
    local fitted=exponent what="wall-clock mean"
    if [[ ${stat} == cpu ]]; then
      fitted=exponent_cpu
      what="CPU time (mean)"
      jq -r ".runs[${i}].rows[] | [.markers, .frame_cpu_us.mean, .table_cpu_us.mean,
             .search_cpu_us.mean, .select_cpu_us.mean] | @tsv" "${json}" >"${data}"
    else
      [[ ${stat} == p50 ]] && fitted=exponent_p50 && what="wall-clock median"
      jq -r ".runs[${i}].rows[] | [.markers, .frame_us.${stat}, .table_us.${stat},
             .search_us.${stat}, .select_us.${stat}] | @tsv" "${json}" >"${data}"
    fi
    local e_frame e_table e_search e_select title
    e_frame=$(jq -r ".runs[${i}].${fitted}.frame | if . == null then \"nan\" else (. * 100 | round / 100 | tostring) end" "${json}")
    e_table=$(jq -r ".runs[${i}].${fitted}.table | if . == null then \"nan\" else (. * 100 | round / 100 | tostring) end" "${json}")
    e_search=$(jq -r ".runs[${i}].${fitted}.search | if . == null then \"nan\" else (. * 100 | round / 100 | tostring) end" "${json}")
    e_select=$(jq -r ".runs[${i}].${fitted}.select | if . == null then \"nan\" else (. * 100 | round / 100 | tostring) end" "${json}")
    if [[ ${mode} == crowd ]]; then
      title="Labeler, one model of every subject (48 markers each), one thread"
    else
      title="Labeler, subject 1's model in a cloud of every subject, one thread"
    fi
    local ghosts
    ghosts=$(jq -r '.ghost_fraction * 100 | round' "${json}")
    gnuplot <<GNUPLOT
set terminal pngcairo size 900,600 font "DejaVu Sans,11" noenhanced
set output "${png}"
set title "${title}\n${ghosts} % ghosts; ${what} per frame; fitted exponent e: time ~ markers^e"
set logscale xy 2
set xlabel "markers in the capture volume"
set ylabel "time per frame (us)"
set grid xtics ytics mxtics mytics
set key top left box opaque
set format y "%g"
set xtics (48, 96, 192, 384, 768)
plot "${data}" using 1:2 with linespoints lw 2 pt 7 title "whole frame (e = ${e_frame})", \
     "${data}" using 1:3 with linespoints lw 2 pt 5 title "distance table (e = ${e_table})", \
     "${data}" using 1:4 with linespoints lw 2 pt 9 title "search (e = ${e_search})", \
     "${data}" using 1:5 with linespoints lw 2 pt 11 title "selection (e = ${e_select})"
GNUPLOT
    echo "${png}"
  done
}

latency() {
  local png="${out_dir}/latency.png" per_decade=20 title="Latency per frame"
  local files=()
  while [[ $# -gt 0 ]]; do
    case $1 in
      -o) png=$2; shift 2 ;;
      --per-decade) per_decade=$2; shift 2 ;;
      --title) title=$2; shift 2 ;;
      -h | --help) usage ;;
      *) files+=("$1"); shift ;;
    esac
  done
  [[ ${#files[@]} -gt 0 ]] || usage
  mkdir -p "$(dirname "${png}")"
  local tmp
  tmp=$(mktemp -d)
  trap 'rm -rf "${tmp}"' RETURN
  local plot="plot " n=0 f
  for f in "${files[@]}"; do
    [[ -f ${f} ]] || { echo "plot.sh: ${f}: no such file" >&2; exit 1; }
    local data="${tmp}/${n}.dat" label stats
    # Bin b holds latencies in [10^(b/N), 10^((b+1)/N)); every bin from the first to the last
    # is written, empty ones as 0, so the steps drop to the axis between separate modes.
    jq -r --argjson k "${per_decade}" '[.latency_us[] | select(. > 0)] as $v | ($v | length) as $n
        | [$v[] | (log10 * $k | floor)] as $b | ($b | min) as $lo | ($b | max) as $hi
        | (reduce $b[] as $i ({}; .[$i | tostring] += 1)) as $count
        | range($lo - 1; $hi + 2) as $i
        | [pow(10; $i / $k), (($count[$i | tostring] // 0) / $n)] | @tsv' "${f}" >"${data}"
    label=$(jq -r '.label // input_filename' "${f}" | tr -d '"')
    stats=$(jq -r '.latency_us | length as $n | sort
        | def q(p): .[((p * $n) | ceil) - 1] | . * 10 | round / 10;
        "\($n) frames; p50 \(q(0.5)), p99 \(q(0.99)), max \(q(1)) us"' "${f}")
    [[ ${n} -gt 0 ]] && plot+=", "
    plot+="\"${data}\" using 1:2 with fsteps lw 2 title \"${label} (${stats})\""
    n=$((n + 1))
  done
  gnuplot <<GNUPLOT
set terminal pngcairo size 900,680 font "DejaVu Sans,11" noenhanced
set output "${png}"
set title "${title} (${per_decade} bins a decade)"
set xlabel "latency (us)"
set ylabel "share of frames"
set logscale x 10
set format x "%g"
set yrange [0:*]
set grid xtics ytics mxtics
set key below left Left reverse box
${plot}
GNUPLOT
  echo "${png}"
}

[[ $# -ge 1 ]] || usage
command=$1
shift
need gnuplot gnuplot-nox
need jq jq
case ${command} in
  scaling)
    [[ $# -ge 1 && $# -le 4 ]] || usage
    scaling "$@"
    ;;
  latency) latency "$@" ;;
  *) usage ;;
esac
