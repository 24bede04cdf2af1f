#!/usr/bin/env sh
# Bring up a virtual CAN interface for the `hardware` test suites, on kernels that have
# the vcan module (this project's CI machines do not). Needs root.
#
#   sudo drivers/can/scripts/vcan-up.sh            # vcan0
#   sudo drivers/can/scripts/vcan-up.sh vcan1
#   MOMASTAGE_CAN_IFACE=vcan0 cargo test -p momastage-can -p momastage-sim --features hardware
#
# A real bus is brought up the same way as on the Cobot Magic: 1 Mbit/s for the arms,
# 500 kbit/s for the base, e.g. `ip link set can_left type can bitrate 1000000 && ip link set up can_left`.
set -eu
IFACE="${1:-vcan0}"
if ! ip link show "$IFACE" >/dev/null 2>&1; then
    modprobe vcan 2>/dev/null || { echo "vcan: kernel module not available" >&2; exit 1; }
    ip link add dev "$IFACE" type vcan
fi
ip link set up "$IFACE"
ip -details link show "$IFACE"
