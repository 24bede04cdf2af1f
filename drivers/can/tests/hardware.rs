//! Real-bus tests over SocketCAN. Off by default: enable the `hardware` feature on a machine
//! whose kernel has CAN, after `scripts/vcan-up.sh` (interface from `MOMASTAGE_CAN_IFACE`,
//! default `vcan0`).

#![cfg(all(feature = "hardware", target_os = "linux"))]
#![allow(clippy::unwrap_used, reason = "tests fail loudly")]

use std::time::Duration;

use momastage_can::{CanId, CanTransport, Frame, IdFilter, SocketCanTransport};

fn iface() -> String {
    std::env::var("MOMASTAGE_CAN_IFACE").unwrap_or_else(|_| "vcan0".to_owned())
}

#[test]
fn frames_cross_between_two_sockets() {
    let a = SocketCanTransport::open(&iface()).unwrap();
    let b = SocketCanTransport::open(&iface()).unwrap();
    let f = Frame::standard8(0x2A5, [0x00, 0x01, 0x5F, 0x90, 0xFF, 0xFF, 0xFA, 0x24]);
    a.send(&f).unwrap();
    assert_eq!(b.recv_timeout(Duration::from_millis(500)).unwrap(), Some(f));
    let e = Frame::new(CanId::extended(0x1ABC_DEF0).unwrap(), &[1, 2, 3]).unwrap();
    a.send(&e).unwrap();
    assert_eq!(b.recv_timeout(Duration::from_millis(500)).unwrap(), Some(e));
}

#[test]
fn filters_and_timeouts() {
    let a = SocketCanTransport::open(&iface()).unwrap();
    let b = SocketCanTransport::open(&iface()).unwrap();
    b.set_filters(&[IdFilter::exact(0x211)]).unwrap();
    a.send(&Frame::standard8(0x221, [0; 8])).unwrap();
    a.send(&Frame::standard8(0x211, [1; 8])).unwrap();
    let got = b.recv_timeout(Duration::from_millis(500)).unwrap().unwrap();
    assert_eq!(got.standard_id(), Some(0x211));
    assert_eq!(b.recv_timeout(Duration::from_millis(50)).unwrap(), None);
    b.set_filters(&[]).unwrap();
}
