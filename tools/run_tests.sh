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

# Three passes. First the integration tests that run in real time (marked `realtime` by the root conftest.py: a
# recorder, a watchdog or a graph that must keep up), one at a time with nothing of ours beside them: beside
# lockstep runs, even at nice 10, with one core busy, a real-time driver did not arm within 30 s (2026-12-18; and
# 2026-12-17 at equal priority: not armed within 20 s, a parameter service not answering). Then, at once, the
# lockstep and in-process integration tests (conftest.LOCKSTEP_SAFE: the experiments, the identification, the
# exact-state and frame tests) in the background, and the unit tests (ros2_ws/src: ROS-free, lockstep or
# time-as-input) on two pytest-xdist workers at nice 19 (IPCS_TEST_WORKERS=0: in this process; the conftest.py at
# the root keeps tests that share a module fixture in one worker). Neither depends on timing: every lockstep answer
# is waited for, so a busy machine makes them slower, not different. The lockstep pass is the longest and keeps
# its core (nice 19 gives way); and on this VM a lockstep chain runs faster beside busy cores than on idle ones
# (the identification, 2026-12-18: 51-83 s beside other tests, 141-189 s alone; docs/performance.md).
# IPCS_TEST_SERIAL=1: the three passes one after another at normal priority (unit, real time, lockstep).
# IPCS_LOCKSTEP_WORKERS=2 puts the lockstep pass on two workers (on two workers with one core busy the rapid
# shift's conductor, a process outside the lockstep, once sent a setpoint after its sample, 2026-12-17 22:30).
# pytest's exit 5 ("no tests collected", e.g. a -k that selects nothing in a pass) counts as success unless every
# pass says it. The lockstep pass's output is printed whole when it ends.
workers=${IPCS_TEST_WORKERS:-2}
xdist=()
[ "$workers" != 0 ] && xdist=(-n "$workers" --dist loadgroup)
lockstep_workers=${IPCS_LOCKSTEP_WORKERS:-0}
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
  echo "[tests] integration tests in real time, one at a time" >&2
  "${realtime_cmd[@]}"; rc_realtime=$?
  started=$(date +%s)
  lockstep_log="$capture_dir/lockstep.log"
  echo "[tests] integration tests in lockstep or in process (in the background; printed when they end)," \
       "and the unit tests beside them at nice 19" >&2
  "${lockstep_cmd[@]}" > "$lockstep_log" 2>&1 &
  lockstep_pid=$!
  nice -n 19 "${unit_cmd[@]}"; rc_unit=$?
  echo "[tests] unit pass over after $(elapsed "$started")" >&2
  wait "$lockstep_pid"; rc_lockstep=$?
  echo "[tests] lockstep pass over after $(elapsed "$started"):" >&2
  cat "$lockstep_log"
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
