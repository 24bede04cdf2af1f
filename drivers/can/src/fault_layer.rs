//! A fault layer between one endpoint and its bus, configured per direction while a test
//! runs: seeded frame loss, delay, reordering, flipped bits, wrong lengths, and bus-off.
//!
//! [`FaultLayer`] wraps any [`CanTransport`] and is one itself, so a driver or a simulated
//! device runs on it unchanged. *Outbound* faults act on what the wrapped endpoint sends,
//! *inbound* faults on what it receives; [`FaultControl`] changes both at any time. On a
//! two-node bus (a simulated device and its host) wrapping the host's endpoint covers both
//! directions of the link: outbound = commands, inbound = feedback.
//!
//! Delayed and held-back frames wait in the layer until their time has come on the layer's
//! clock and leave at the wrapped endpoint's next `send` or receive call. Drivers poll
//! their transport at least every tick, so a delay is exact to within one tick of the task
//! that owns the endpoint. Every random choice comes from one [`SplitMix64`] seeded by
//! [`FaultControl::reseed`], so the same seed and the same traffic give the same faults.
//!
//! A bus-off controller is off the bus both ways: `send` fails with [`CanError::BusOff`]
//! and nothing is received, until [`FaultControl::set_bus_off`] puts it back.

use std::fmt;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use crate::clock::Clock;
use crate::error::{CanError, Result};
use crate::frame::{Frame, IdFilter};
use crate::transport::CanTransport;
use crate::virtual_bus::SplitMix64;

/// Longest the layer waits on the wrapped transport at a time on a real clock, so held
/// frames leave close to their time.
const REAL_TIME_SLICE: Duration = Duration::from_millis(1);

/// Faults applied to the frames going one way through a [`FaultLayer`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkFaults {
    /// Probability in 0..=1 that a frame is lost (1.0: the link is silent).
    pub loss: f64,
    /// Probability in 0..=1 that one payload bit of a frame is flipped.
    pub bit_flip: f64,
    /// Probability in 0..=1 that a frame arrives with fewer bytes than were sent (a length
    /// drawn from 0..len).
    pub wrong_length: f64,
    /// Transit time added to every frame.
    pub delay: Duration,
    /// Probability in 0..=1 that a frame is held back [`LinkFaults::reorder_hold`] longer,
    /// so frames sent after it overtake it.
    pub reorder: f64,
    /// The extra hold of a reordered frame.
    pub reorder_hold: Duration,
}

impl LinkFaults {
    /// No faults.
    pub const NONE: Self = Self {
        loss: 0.0,
        bit_flip: 0.0,
        wrong_length: 0.0,
        delay: Duration::ZERO,
        reorder: 0.0,
        reorder_hold: Duration::ZERO,
    };

    /// Only loss, with probability `p`.
    #[must_use]
    pub const fn loss(p: f64) -> Self {
        Self {
            loss: p,
            ..Self::NONE
        }
    }

    /// Every frame lost: the far end has gone silent.
    pub const SILENT: Self = Self::loss(1.0);
}

impl Default for LinkFaults {
    fn default() -> Self {
        Self::NONE
    }
}

/// What a [`FaultLayer`] did to the frames going one way.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Frames offered to the layer in this direction.
    pub offered: u64,
    /// Frames passed on (possibly altered).
    pub passed: u64,
    /// Frames lost.
    pub lost: u64,
    /// Frames passed on with a flipped bit.
    pub flipped: u64,
    /// Frames passed on shorter than sent.
    pub shortened: u64,
    /// Frames held back to be overtaken.
    pub reordered: u64,
    /// Sends refused because the controller was bus-off (outbound only).
    pub refused: u64,
}

/// Counters of a [`FaultLayer`], per direction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultStats {
    /// What the wrapped endpoint sent.
    pub outbound: LinkStats,
    /// What the wrapped endpoint was to receive.
    pub inbound: LinkStats,
}

#[derive(Default)]
struct Held {
    /// (release time, sequence number, frame), in release order.
    frames: Vec<(Duration, u64, Frame)>,
}

impl Held {
    fn push(&mut self, at: Duration, seq: u64, frame: Frame) {
        let i = self
            .frames
            .partition_point(|(t, s, _)| (*t, *s) <= (at, seq));
        self.frames.insert(i, (at, seq, frame));
    }

    fn pop_due(&mut self, now: Duration) -> Option<Frame> {
        match self.frames.first() {
            Some((at, _, _)) if *at <= now => Some(self.frames.remove(0).2),
            _ => None,
        }
    }

    fn next_release(&self) -> Option<Duration> {
        self.frames.first().map(|(at, _, _)| *at)
    }
}

struct LayerState {
    outbound: LinkFaults,
    inbound: LinkFaults,
    bus_off: bool,
    rng: SplitMix64,
    seq: u64,
    out_held: Held,
    in_held: Held,
    stats: FaultStats,
}

impl LayerState {
    fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.rng.next_f64() < p
    }

    /// Apply `faults` to `frame`; `Some(release time)` if it goes on.
    fn admit(
        &mut self,
        mut frame: Frame,
        now: Duration,
        inbound: bool,
    ) -> Option<(Duration, Frame)> {
        let faults = if inbound { self.inbound } else { self.outbound };
        let mut stats = if inbound {
            self.stats.inbound
        } else {
            self.stats.outbound
        };
        stats.offered += 1;
        let result = if self.chance(faults.loss) {
            stats.lost += 1;
            None
        } else {
            if !frame.is_empty() && self.chance(faults.bit_flip) {
                let bits = u64::try_from(frame.len() * 8).unwrap_or(64);
                let bit = usize::try_from(self.rng.next_u64() % bits).unwrap_or(0);
                frame = frame.with_bit_flipped(bit);
                stats.flipped += 1;
            }
            if !frame.is_empty() && self.chance(faults.wrong_length) {
                let len = frame.len();
                let short = usize::try_from(self.rng.next_u64() % len as u64).unwrap_or(0);
                if let Ok(f) = Frame::new(frame.id(), &frame.data()[..short]) {
                    frame = f;
                    stats.shortened += 1;
                }
            }
            let mut at = now + faults.delay;
            if self.chance(faults.reorder) {
                at += faults.reorder_hold;
                stats.reordered += 1;
            }
            stats.passed += 1;
            Some((at, frame))
        };
        if inbound {
            self.stats.inbound = stats;
        } else {
            self.stats.outbound = stats;
        }
        result
    }
}

/// The handle a test keeps to change a [`FaultLayer`]'s faults while it runs.
#[derive(Clone)]
pub struct FaultControl {
    state: Arc<Mutex<LayerState>>,
}

impl fmt::Debug for FaultControl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("FaultControl")
            .field("stats", &self.stats())
            .finish_non_exhaustive()
    }
}

fn lock(m: &Mutex<LayerState>) -> MutexGuard<'_, LayerState> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl FaultControl {
    /// Faults on what the wrapped endpoint sends, from now on.
    pub fn set_outbound(&self, faults: LinkFaults) {
        lock(&self.state).outbound = faults;
    }

    /// Faults on what the wrapped endpoint receives, from now on.
    pub fn set_inbound(&self, faults: LinkFaults) {
        lock(&self.state).inbound = faults;
    }

    /// Take the controller off the bus (`true`: sends fail with [`CanError::BusOff`],
    /// nothing is received, held frames are discarded) or put it back.
    pub fn set_bus_off(&self, off: bool) {
        let mut s = lock(&self.state);
        s.bus_off = off;
        if off {
            s.out_held = Held::default();
            s.in_held = Held::default();
        }
    }

    /// Restart the fault generator from `seed`.
    pub fn reseed(&self, seed: u64) {
        lock(&self.state).rng = SplitMix64::new(seed);
    }

    /// Remove every fault (held frames still leave at their time).
    pub fn heal(&self) {
        let mut s = lock(&self.state);
        s.outbound = LinkFaults::NONE;
        s.inbound = LinkFaults::NONE;
        s.bus_off = false;
    }

    /// Counters so far.
    #[must_use]
    pub fn stats(&self) -> FaultStats {
        lock(&self.state).stats
    }
}

/// A [`CanTransport`] that applies [`LinkFaults`] to the frames of the transport it wraps.
///
/// ```
/// use std::sync::Arc;
/// use std::time::Duration;
/// use momastage_can::{CanTransport, FaultLayer, Frame, LinkFaults, VirtualBus, VirtualClock};
///
/// let clock = VirtualClock::new();
/// let bus = VirtualBus::with_clock("t", Arc::new(clock.clone()));
/// let device = bus.node("device");
/// let host = FaultLayer::new(Arc::new(bus.node("host")), Arc::new(clock.clone()), 7);
/// let faults = host.control();
///
/// faults.set_inbound(LinkFaults { delay: Duration::from_millis(5), ..LinkFaults::NONE });
/// device.send(&Frame::standard8(0x2A1, [0; 8]))?;
/// assert_eq!(host.try_recv()?, None);
/// clock.advance(Duration::from_millis(5));
/// assert!(host.try_recv()?.is_some());
///
/// faults.set_bus_off(true);
/// assert!(host.send(&Frame::standard8(0x150, [1, 0, 0, 0, 0, 0, 0, 0])).is_err());
/// # Ok::<(), momastage_can::CanError>(())
/// ```
pub struct FaultLayer {
    inner: Arc<dyn CanTransport>,
    clock: Arc<dyn Clock>,
    control: FaultControl,
}

impl fmt::Debug for FaultLayer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("FaultLayer")
            .field("inner", &self.inner.name())
            .field("stats", &self.control.stats())
            .finish_non_exhaustive()
    }
}

impl FaultLayer {
    /// Wrap `inner`, timing delays on `clock` (the bus's), with no faults yet and the fault
    /// generator seeded with `seed`.
    #[must_use]
    pub fn new(inner: Arc<dyn CanTransport>, clock: Arc<dyn Clock>, seed: u64) -> Self {
        Self {
            inner,
            clock,
            control: FaultControl {
                state: Arc::new(Mutex::new(LayerState {
                    outbound: LinkFaults::NONE,
                    inbound: LinkFaults::NONE,
                    bus_off: false,
                    rng: SplitMix64::new(seed),
                    seq: 0,
                    out_held: Held::default(),
                    in_held: Held::default(),
                    stats: FaultStats::default(),
                })),
            },
        }
    }

    /// The handle that changes this layer's faults.
    #[must_use]
    pub fn control(&self) -> FaultControl {
        self.control.clone()
    }

    /// Send the outbound frames whose time has come.
    fn flush(&self, now: Duration) -> Result<()> {
        loop {
            let Some(f) = lock(&self.control.state).out_held.pop_due(now) else {
                return Ok(());
            };
            self.inner.send(&f)?;
        }
    }

    /// Take every frame the wrapped transport has ready into the inbound hold, and return
    /// the first one due.
    fn pump(&self, now: Duration) -> Result<Option<Frame>> {
        while let Some(f) = self.inner.try_recv()? {
            self.take_inbound(f, now);
        }
        Ok(lock(&self.control.state).in_held.pop_due(now))
    }

    fn take_inbound(&self, f: Frame, now: Duration) {
        let mut s = lock(&self.control.state);
        if s.bus_off {
            return;
        }
        if let Some((at, f)) = s.admit(f, now, true) {
            s.seq += 1;
            let seq = s.seq;
            s.in_held.push(at, seq, f);
        }
    }
}

impl CanTransport for FaultLayer {
    fn send(&self, frame: &Frame) -> Result<()> {
        let now = self.clock.now();
        {
            let mut s = lock(&self.control.state);
            if s.bus_off {
                s.stats.outbound.offered += 1;
                s.stats.outbound.refused += 1;
                return Err(CanError::BusOff);
            }
            if let Some((at, f)) = s.admit(*frame, now, false) {
                s.seq += 1;
                let seq = s.seq;
                s.out_held.push(at, seq, f);
            }
        }
        self.flush(now)
    }

    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Frame>> {
        let now = self.clock.now();
        self.flush(now)?;
        if let Some(f) = self.pump(now)? {
            return Ok(Some(f));
        }
        if self.clock.is_virtual() {
            return Ok(None);
        }
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            let now = self.clock.now();
            let next = {
                let s = lock(&self.control.state);
                [s.in_held.next_release(), s.out_held.next_release()]
            };
            let wait = next
                .into_iter()
                .flatten()
                .map(|at| at.saturating_sub(now))
                .fold(left.min(REAL_TIME_SLICE), Duration::min);
            if let Some(f) = self.inner.recv_timeout(wait)? {
                self.take_inbound(f, self.clock.now());
            }
            let now = self.clock.now();
            self.flush(now)?;
            if let Some(f) = self.pump(now)? {
                return Ok(Some(f));
            }
        }
    }

    fn set_filters(&self, filters: &[IdFilter]) -> Result<()> {
        self.inner.set_filters(filters)
    }

    fn name(&self) -> &str {
        self.inner.name()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;
    use crate::clock::VirtualClock;
    use crate::virtual_bus::VirtualBus;

    fn pair(seed: u64) -> (VirtualClock, crate::VirtualNode, FaultLayer) {
        let clock = VirtualClock::new();
        let bus = VirtualBus::with_clock("t", Arc::new(clock.clone()));
        let device = bus.node("device");
        let host = FaultLayer::new(Arc::new(bus.node("host")), Arc::new(clock.clone()), seed);
        (clock, device, host)
    }

    fn f(b: u8) -> Frame {
        Frame::standard8(0x100, [b, 1, 2, 3, 4, 5, 6, 7])
    }

    fn drain(host: &FaultLayer) -> Vec<Frame> {
        std::iter::from_fn(|| host.try_recv().unwrap()).collect()
    }

    #[test]
    fn loss_rates_are_seeded_and_close_to_the_probability() {
        for (p, lo, hi) in [(0.01, 0, 30), (0.1, 60, 140), (1.0, 1000, 1000)] {
            let run = |seed| {
                let (_c, device, host) = pair(seed);
                host.control().set_inbound(LinkFaults::loss(p));
                let mut got = Vec::new();
                for i in 0..1000u32 {
                    device.send(&f(i.to_le_bytes()[0])).unwrap();
                    got.extend(drain(&host).iter().map(|x| x.data()[0]));
                }
                (got, host.control().stats().inbound)
            };
            let (a, stats) = run(3);
            assert_eq!(run(3).0, a, "same seed, same losses");
            assert!(stats.lost >= lo && stats.lost <= hi, "p = {p}: {stats:?}");
            assert_eq!(stats.lost + stats.passed, 1000);
        }
    }

    #[test]
    fn delay_holds_frames_until_their_time() {
        let (clock, device, host) = pair(0);
        host.control().set_outbound(LinkFaults {
            delay: Duration::from_millis(4),
            ..LinkFaults::NONE
        });
        host.send(&f(1)).unwrap();
        assert_eq!(device.try_recv().unwrap(), None);
        clock.advance(Duration::from_millis(4));
        // The held frame leaves at the host's next call.
        assert_eq!(host.try_recv().unwrap(), None);
        assert_eq!(device.try_recv().unwrap(), Some(f(1)));
    }

    #[test]
    fn reordered_frames_are_overtaken() {
        let (clock, device, host) = pair(0);
        host.control().set_inbound(LinkFaults {
            reorder: 1.0,
            reorder_hold: Duration::from_millis(10),
            ..LinkFaults::NONE
        });
        device.send(&f(1)).unwrap();
        assert!(drain(&host).is_empty());
        host.control().set_inbound(LinkFaults::NONE);
        clock.advance(Duration::from_millis(2));
        device.send(&f(2)).unwrap();
        assert_eq!(drain(&host), vec![f(2)]);
        clock.advance(Duration::from_millis(8));
        assert_eq!(drain(&host), vec![f(1)]);
        assert_eq!(host.control().stats().inbound.reordered, 1);
    }

    #[test]
    fn corruption_flips_one_bit_or_shortens() {
        let (_c, device, host) = pair(5);
        host.control().set_inbound(LinkFaults {
            bit_flip: 1.0,
            ..LinkFaults::NONE
        });
        device.send(&f(0)).unwrap();
        let got = host.try_recv().unwrap().unwrap();
        let diff: u32 = got
            .data()
            .iter()
            .zip(f(0).data())
            .map(|(a, b)| (a ^ b).count_ones())
            .sum();
        assert_eq!(diff, 1);
        host.control().set_inbound(LinkFaults {
            wrong_length: 1.0,
            ..LinkFaults::NONE
        });
        device.send(&f(0)).unwrap();
        let got = host.try_recv().unwrap().unwrap();
        assert!(got.len() < 8);
        assert_eq!(got.data(), &f(0).data()[..got.len()]);
    }

    #[test]
    fn on_a_real_clock_a_delayed_frame_arrives_within_the_wait() {
        let clock: Arc<dyn Clock> = Arc::new(crate::clock::SystemClock::new());
        let bus = VirtualBus::with_clock("t", Arc::clone(&clock));
        let device = bus.node("device");
        let host = FaultLayer::new(Arc::new(bus.node("host")), clock, 0);
        host.control().set_inbound(LinkFaults {
            delay: Duration::from_millis(3),
            ..LinkFaults::NONE
        });
        device.send(&f(4)).unwrap();
        // Held for its delay, then handed over inside a generous wait.
        assert_eq!(
            host.recv_timeout(Duration::from_secs(5)).unwrap(),
            Some(f(4))
        );
        assert_eq!(host.recv_timeout(Duration::from_millis(2)).unwrap(), None);
    }

    #[test]
    fn bus_off_refuses_sends_and_hears_nothing() {
        let (_c, device, host) = pair(0);
        host.control().set_bus_off(true);
        assert!(matches!(host.send(&f(1)), Err(CanError::BusOff)));
        device.send(&f(2)).unwrap();
        assert_eq!(host.try_recv().unwrap(), None);
        assert_eq!(device.try_recv().unwrap(), None);
        host.control().set_bus_off(false);
        host.send(&f(3)).unwrap();
        assert_eq!(device.try_recv().unwrap(), Some(f(3)));
        assert_eq!(host.control().stats().outbound.refused, 1);
    }
}
