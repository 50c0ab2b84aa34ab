#!/usr/bin/env bash
# lcm-spy on the package's LCM types: builds the type jar from lcmtypes/*.lcm with the lcm wheel's lcm-gen and
# lcm.jar (javac + jar), then starts the wheel's lcm-spy with the jar on its CLASSPATH, so that it decodes
# marker_frame_t, driver_status_t and sim_trial_event_t field by field.
#   bash tools/lcm_spy.sh [--build-only] [LCM-SPY OPTIONS]     e.g. --lcm-url='udpm://239.255.76.67:7667?ttl=0'
# The jar goes to build/lcm_spy/dmp_recognition_lcmtypes.jar ($LCM_SPY_BUILD_DIR overrides the folder) and is
# rebuilt when a type changes. Without a Java runtime (or without javac to build the jar, or without a display
# for the GUI) it says so and exits 0 without doing anything else.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
say() { printf 'lcm_spy: %s\n' "$*"; }
build_only=false
if [ "${1:-}" = "--build-only" ]; then build_only=true; shift; fi

if [ -f "$here/tools/env.sh" ] && ! command -v lcm-gen >/dev/null 2>&1; then
  set +u; source "$here/tools/env.sh"; set -u
fi
if ! command -v java >/dev/null 2>&1; then
  say "skipped: no Java runtime (java) on PATH; install one (Debian: apt-get install default-jre-headless) to use lcm-spy"
  exit 0
fi
for tool in javac jar; do
  if ! command -v "$tool" >/dev/null 2>&1; then
    say "skipped: no $tool to build the type jar; install a JDK (Debian: apt-get install default-jdk-headless)"
    exit 0
  fi
done
python="$(command -v python || command -v python3)"
lcm_jar="$("$python" -c 'import lcm, pathlib; print(pathlib.Path(lcm.__file__).resolve().parent.parent / "share" / "java" / "lcm.jar")' 2>/dev/null || true)"
if [ -z "$lcm_jar" ] || [ ! -f "$lcm_jar" ]; then
  say "error: lcm.jar of the lcm wheel not found (pip install lcm==1.5.3 into the project venv: tools/bootstrap.sh)" >&2
  exit 2
fi
if ! command -v lcm-gen >/dev/null 2>&1; then
  say "error: lcm-gen not found (the lcm wheel's; source tools/env.sh)" >&2
  exit 2
fi

out="${LCM_SPY_BUILD_DIR:-$here/build/lcm_spy}"
jar_file="$out/dmp_recognition_lcmtypes.jar"
types=("$here"/lcmtypes/*.lcm)
stale=false
[ -f "$jar_file" ] || stale=true
for t in "${types[@]}"; do [ "$t" -nt "$jar_file" ] && stale=true; done
if $stale; then
  rm -rf "$out/java" "$out/classes"
  mkdir -p "$out/java" "$out/classes"
  lcm-gen --java --jpath "$out/java" "${types[@]}" >/dev/null
  mapfile -t sources < <(find "$out/java" -name '*.java' | sort)
  javac -nowarn -cp "$lcm_jar" -d "$out/classes" "${sources[@]}"
  jar cf "$jar_file.part" -C "$out/classes" .
  mv "$jar_file.part" "$jar_file"
  say "built $jar_file (${#types[@]} types)"
fi
if $build_only; then
  echo "$jar_file"
  exit 0
fi
if [ -z "${DISPLAY:-}" ] && [ -z "${WAYLAND_DISPLAY:-}" ]; then
  say "skipped: lcm-spy is a GUI and there is no display (DISPLAY unset); the type jar is $jar_file"
  exit 0
fi
export CLASSPATH="$jar_file${CLASSPATH:+:$CLASSPATH}"
exec lcm-spy "$@"
