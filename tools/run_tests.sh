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

# Two pytest-xdist workers, one per core (IPCS_TEST_WORKERS=0 runs in this process); the conftest.py at the root
# keeps tests that share a module fixture in one worker. The integration tests go first: they are the long ones.
workers=${IPCS_TEST_WORKERS:-2}
xdist=()
[ "$workers" != 0 ] && xdist=(-n "$workers" --dist loadgroup)
python -m pytest tests ros2_ws/src -p no:cacheprovider --durations=25 "${xdist[@]}" "$@"
rc=$?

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
