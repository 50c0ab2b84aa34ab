#!/usr/bin/env bash
# Run every test/rostest/*.test with rostest; each spawns its own master on a free port (no --reuse-master).
# Files are given by path: the package-name form cannot resolve them because build/ws/src links back here.
# Needs tools/env.sh sourced (venv first on PATH so node shebangs find rospy + torch).
set -uo pipefail
cd "$(dirname "$0")/.."
shopt -s nullglob
tests=(test/rostest/*.test)
if [ ${#tests[@]} -eq 0 ]; then echo "rostest: no .test files"; exit 0; fi
export ROS_HOME="${ROS_HOME:-$PWD/build/ros_home}"
mkdir -p "$ROS_HOME"
passed=0; failed=0
for t in "${tests[@]}"; do
  echo "== rostest $t"
  # not --text: with --text rostest exits 0 even when a test node fails (checked with rostest 1.15.15)
  log="$ROS_HOME/$(basename "$t" .test).out"
  if timeout 300 rostest "$PWD/$t" > "$log" 2>&1 && ! grep -q "RESULT: FAIL" "$log"; then
    tail -6 "$log"
    passed=$((passed + 1))
  else
    failed=$((failed + 1)); cat "$log"; echo "rostest FAILED: $t"
  fi
done
echo "rostest: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
