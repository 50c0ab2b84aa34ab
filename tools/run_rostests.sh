#!/usr/bin/env bash
# Run every test/rostest/*.test with rostest; each spawns its own master on a port the OS picks (rostest's
# default without --reuse-master), so several run at once: ROSTEST_JOBS at a time (default: one per CPU; 1 runs
# them one after the other). Files are given by path: the package-name form cannot resolve them because
# build/ws/src links back here. Needs tools/env.sh sourced (venv first on PATH so node shebangs find rospy + torch).
set -uo pipefail
cd "$(dirname "$0")/.."
shopt -s nullglob
tests=(test/rostest/*.test)
if [ ${#tests[@]} -eq 0 ]; then echo "rostest: no .test files"; exit 0; fi
export ROS_HOME="${ROS_HOME:-$PWD/build/ros_home}"
mkdir -p "$ROS_HOME"
# every <test> writes its results to a file named after its test-name: two files with one name would overwrite each
# other's results when they run at once
dup="$(grep -ho 'test-name="[^"]*"' "${tests[@]}" | sort | uniq -d)"
if [ -n "$dup" ]; then echo "rostest: test-name used by more than one <test>: $dup"; exit 2; fi
jobs_max="${ROSTEST_JOBS:-$(nproc)}"
[[ "$jobs_max" =~ ^[1-9][0-9]*$ ]] || { echo "ROSTEST_JOBS must be a positive whole number, got '$jobs_max'"; exit 2; }

run_one() {  # one rostest; its output in $ROS_HOME/<name>.out, its verdict (0 passed) in <name>.rc
  local t="$1" name log
  name="$(basename "$t" .test)"
  log="$ROS_HOME/$name.out"
  # not --text: with --text rostest exits 0 even when a test node fails (checked with rostest 1.15.15)
  if timeout 300 rostest "$PWD/$t" > "$log" 2>&1 && ! grep -q "RESULT: FAIL" "$log"; then
    echo 0 > "$ROS_HOME/$name.rc"
  else
    echo 1 > "$ROS_HOME/$name.rc"
  fi
}

start=$SECONDS
running=0
for t in "${tests[@]}"; do
  rm -f "$ROS_HOME/$(basename "$t" .test).rc"
  if [ "$running" -ge "$jobs_max" ]; then wait -n; running=$((running - 1)); fi
  echo "== rostest $t (started)"
  run_one "$t" &
  running=$((running + 1))
done
wait

passed=0; failed=0
for t in "${tests[@]}"; do  # reports in file order, whatever the order they finished in
  name="$(basename "$t" .test)"
  echo "== rostest $t"
  if [ "$(cat "$ROS_HOME/$name.rc" 2>/dev/null)" = 0 ]; then
    tail -6 "$ROS_HOME/$name.out"
    passed=$((passed + 1))
  else
    failed=$((failed + 1)); cat "$ROS_HOME/$name.out"; echo "rostest FAILED: $t"
  fi
done
echo "rostest: $passed passed, $failed failed ($((SECONDS - start)) s, $jobs_max at a time)"
[ "$failed" -eq 0 ]
