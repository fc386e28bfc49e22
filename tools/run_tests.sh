#!/usr/bin/env bash
# Runs the whole test suite in the environment of tools/env.sh (make sources it).
#
# While the tests run, tcpdump (when present and we are root; .ci/run installs it)
# captures every non-loopback interface. Any DDS/RTPS packet seen there (UDP to the
# RTPS multicast group or to the RTPS port range) fails the run: everything must
# stay on loopback.
set -uo pipefail
cd "$(dirname "$0")/.."
capture_dir=$(mktemp -d /tmp/ipcs-netcheck.XXXXXX)
pids=()
if command -v tcpdump >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
  for dev in $(ip -o link show up 2>/dev/null | awk -F': ' '{print $2}' | cut -d@ -f1); do
    [ "$dev" = lo ] && continue
    tcpdump -i "$dev" -n -s 128 -w "$capture_dir/$dev.pcap" 'udp or tcp' >/dev/null 2>&1 &
    pids+=($!)
  done
  sleep 1
  echo "[netcheck] capturing on non-loopback interfaces: $(ls "$capture_dir" | sed 's/.pcap//' | tr '\n' ' ')" >&2
else
  echo "[netcheck] tcpdump not available (or not root): network capture skipped" >&2
fi

# Three passes, in two phases. First the integration tests that run in real time (marked `realtime` by the root
# conftest.py: a recorder, a watchdog or a graph that must keep up), one at a time, with no stack of ours beside
# them, and the unit tests (ros2_ws/src: ROS-free, lockstep or time-as-input, no process at SCHED_FIFO) on two
# pytest-xdist workers at nice 19 in the background: they take the CPU the real-time pass leaves (the real-time
# nodes run at SCHED_FIFO where allowed, and nice 19 gives way to the rest). Then the lockstep and in-process
# integration tests (conftest.LOCKSTEP_SAFE: the experiments, the identification, the exact-state and frame
# tests) on two workers, while the unit pass, if not done, goes on at nice 19. Neither the unit nor the lockstep
# tests depend on timing: every lockstep answer is waited for, so a busy machine makes them slower, not
# different. (Dropped on 2026-12-18: lockstep beside the real-time pass, at nice 10. Lockstep stacks of ours beside
# a real-time stack: with one core busy a real-time driver did not arm within 30 s; docs/performance.md.)
# IPCS_TEST_SERIAL=1: the three passes one after another at normal priority (unit, real time, lockstep).
# IPCS_TEST_WORKERS / IPCS_LOCKSTEP_WORKERS (2 each): xdist workers of the unit / lockstep pass (0: in process;
# the conftest.py at the root keeps tests that share a module fixture in one worker).
# pytest's exit 5 ("no tests collected", e.g. a -k that selects nothing in a pass) counts as success unless every
# pass says it. The unit pass's output is printed whole when it ends.
# Ctrl-C: a plain `command &` of a non-interactive bash starts with SIGINT ignored, and Python then raises no
# KeyboardInterrupt (the background pass ran on after Ctrl-C). Started from a subshell (`trap - INT` says it), the
# background pass gets Ctrl-C too, stops, and runs its teardowns (tests/integration/test_run_tests_script.py).
workers=${IPCS_TEST_WORKERS:-2}
xdist=()
[ "$workers" != 0 ] && xdist=(-n "$workers" --dist loadgroup)
lockstep_workers=${IPCS_LOCKSTEP_WORKERS:-2}
lockstep_xdist=()
[ "$lockstep_workers" != 0 ] && lockstep_xdist=(-n "$lockstep_workers" --dist loadgroup)
lockstep_cmd=(python -m pytest tests -m "not realtime" -p no:cacheprovider --durations=15 "${lockstep_xdist[@]}" "$@")
unit_cmd=(python -m pytest ros2_ws/src -p no:cacheprovider --durations=15 "${xdist[@]}" "$@")
realtime_cmd=(python -m pytest tests -m realtime -p no:cacheprovider --durations=15 "$@")
elapsed() { echo "$(( $(date +%s) - $1 )) s"; }
if [ "${IPCS_TEST_SERIAL:-0}" = 1 ]; then
  "${unit_cmd[@]}"; rc_unit=$?
  echo "[tests] integration tests in real time, one at a time" >&2
  "${realtime_cmd[@]}"; rc_realtime=$?
  echo "[tests] integration tests in lockstep or in process" >&2
  "${lockstep_cmd[@]}"; rc_lockstep=$?
else
  started=$(date +%s)
  unit_log="$capture_dir/unit.log"
  echo "[tests] unit tests at nice 19 in the background (printed when they end)" >&2
  ( trap - INT; nice -n 19 "${unit_cmd[@]}"; rc=$?; date +%s > "$capture_dir/unit.end"; exit $rc ) > "$unit_log" 2>&1 &
  unit_pid=$!
  echo "[tests] integration tests in real time, one at a time" >&2
  "${realtime_cmd[@]}"; rc_realtime=$?
  echo "[tests] real-time pass over after $(elapsed "$started"); integration tests in lockstep or in process" >&2
  "${lockstep_cmd[@]}"; rc_lockstep=$?
  echo "[tests] lockstep pass over after $(elapsed "$started")" >&2
  wait "$unit_pid"; rc_unit=$?
  echo "[tests] unit pass over after $(( $(cat "$capture_dir/unit.end" 2>/dev/null || date +%s) - started )) s:" >&2
  cat "$unit_log"
fi
# Two passes' exit codes as one: 5 ("no tests collected") only when both say it, else the first failure.
combined() {
  if [ "$1" -eq 5 ] && [ "$2" -eq 5 ]; then echo 5
  elif [ "$1" -eq 5 ]; then echo "$2"
  elif [ "$2" -eq 5 ] || [ "$1" -ne 0 ]; then echo "$1"
  else echo "$2"
  fi
}
rc=$(combined "$rc_unit" "$(combined "$rc_realtime" "$rc_lockstep")")

if [ ${#pids[@]} -gt 0 ]; then
  sleep 1
  kill "${pids[@]}" 2>/dev/null; wait "${pids[@]}" 2>/dev/null
  rtps_filter='udp and (dst net 239.255.0.0/16 or dst portrange 7400-7999 or src portrange 7400-7999)'
  leaks=0
  for pcap in "$capture_dir"/*.pcap; do
    [ -s "$pcap" ] || continue
    n=$(tcpdump -n -r "$pcap" "$rtps_filter" 2>/dev/null | wc -l)
    total=$(tcpdump -n -r "$pcap" 2>/dev/null | wc -l)
    echo "[netcheck] $(basename "$pcap" .pcap): $n DDS/RTPS packets, $total packets in all" >&2
    if [ "$n" -gt 0 ]; then
      tcpdump -n -r "$pcap" "$rtps_filter" 2>/dev/null | head -5 >&2
      leaks=$((leaks + n))
    fi
  done
  if [ "$leaks" -gt 0 ]; then
    echo "[netcheck] FAILED: $leaks DDS packets left loopback during the tests" >&2
    [ $rc -eq 0 ] && rc=1
  else
    echo "[netcheck] ok: no DDS packet on a non-loopback interface" >&2
  fi
fi
rm -rf "$capture_dir"
exit $rc
