#!/usr/bin/env bash
# Installs a build tree into a temporary prefix, configures and builds the standalone consumer
# project (clients/examples/consumer) against it through find_package(mocap), and runs the result
# with no arguments, which must print its usage and exit 2.
#   find_package.sh CMAKE BUILD_DIR [CONSUMER_CMAKE_ARG...]
set -euo pipefail

if (($# < 2)); then
  echo "usage: $0 CMAKE BUILD_DIR [CONSUMER_CMAKE_ARG...]" >&2
  exit 2
fi
cmake_bin=$1
build_dir=$(cd "$2" && pwd -P)
shift 2
source_dir=$(cd "$(dirname "$0")/../.." && pwd -P)
consumer_dir=$source_dir/clients/examples/consumer

work=$(mktemp -d "${TMPDIR:-/tmp}/mocap-find-package.XXXXXX")
trap 'rm -rf "$work"' EXIT
prefix=$work/prefix

fail() {
  echo "FAIL: $*" >&2
  exit 1
}

echo "== install $build_dir into $prefix"
"$cmake_bin" --install "$build_dir" --prefix "$prefix"

config=$(find "$prefix" -path '*/cmake/mocap/mocapConfig.cmake' -print -quit)
[[ -n $config ]] || fail "no mocapConfig.cmake under $prefix"
package_dir=$(dirname "$config")
# The package must be relocatable and must not hand the project's warning or sanitizer flags to
# its consumers.
if grep -rlF -e "$build_dir" -e "$source_dir" "$package_dir"; then
  fail "the installed package refers to the build or source tree"
fi
if grep -rnE 'mocap_warnings|-fsanitize|-W(all|extra|conversion|shadow)' "$package_dir"; then
  fail "the installed package carries the project's warning or sanitizer flags"
fi
[[ -x $prefix/bin/mocap-part-pose ]] || fail "mocap-part-pose not installed in $prefix/bin"
cmp "$source_dir/clients/examples/part_pose.cpp" "$prefix/share/mocap/examples/part_pose.cpp"
cmp "$consumer_dir/CMakeLists.txt" "$prefix/share/mocap/examples/consumer/CMakeLists.txt"

echo "== configure $consumer_dir"
# The package registry is off so that only the temporary prefix can provide mocap.
"$cmake_bin" -S "$consumer_dir" -B "$work/consumer" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$prefix" -DCMAKE_FIND_USE_PACKAGE_REGISTRY=OFF "$@"
found=$(sed -n 's/^mocap_DIR:PATH=//p' "$work/consumer/CMakeCache.txt")
[[ $found == "$package_dir" ]] || fail "mocap found in '$found', not in $package_dir"

echo "== build"
"$cmake_bin" --build "$work/consumer"

echo "== run with no arguments"
status=0
"$work/consumer/part-pose" 2>"$work/stderr" || status=$?
cat "$work/stderr" >&2
((status == 2)) || fail "part-pose exited $status, expected 2 (usage)"
grep -q '^usage: ' "$work/stderr" || fail "part-pose printed no usage line"
echo "OK: find_package(mocap) from $prefix"
