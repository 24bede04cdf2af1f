//! An in-process CAN bus: any number of nodes, broadcast delivery, and injectable loss,
//! delay and corruption. Deterministic for a given fault seed.

use std::collections::VecDeque;
use std::fmt;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError, Weak};
use std::time::{Duration, Instant};

use crate::clock::{Clock, SystemClock};
use crate::error::Result;
use crate::frame::{Frame, IdFilter, passes};
use crate::transport::CanTransport;

/// Receive-queue length per node, about 1.3 s of one Piper arm's traffic. A full queue drops
/// new frames and counts them, as a socket's receive buffer does.
pub const DEFAULT_QUEUE_CAPACITY: usize = 4096;

/// Faults applied to every frame sent on a [`VirtualBus`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultConfig {
    /// Probability in 0..=1 that a frame reaches no receiver.
    pub loss: f64,
    /// Probability in 0..=1 that one payload bit of a delivered frame is flipped.
    pub corruption: f64,
    /// Transit time added to every frame.
    pub delay: Duration,
    /// Seed for the fault generator.
    pub seed: u64,
}

impl FaultConfig {
    /// No faults.
    pub const NONE: Self = Self {
        loss: 0.0,
        corruption: 0.0,
        delay: Duration::ZERO,
        seed: 0,
    };
}

impl Default for FaultConfig {
    fn default() -> Self {
        Self::NONE
    }
}

/// Counters for a bus.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BusStats {
    /// Frames sent by any node.
    pub sent: u64,
    /// Frames dropped by injected loss.
    pub lost: u64,
    /// Frames delivered with a flipped bit.
    pub corrupted: u64,
    /// Frame copies placed in receive queues.
    pub delivered: u64,
    /// Frame copies dropped because a receive queue was full.
    pub overflowed: u64,
}

/// A small deterministic generator (SplitMix64) for fault injection.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator with the given seed.
    #[must_use]
    pub const fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform float in `[0, 1)`.
    pub fn next_f64(&mut self) -> f64 {
        // 53 random mantissa bits; the cast is exact.
        #[allow(clippy::cast_precision_loss, reason = "53-bit value is exact in f64")]
        let v = (self.next_u64() >> 11) as f64;
        v / (1u64 << 53) as f64
    }
}

/// A shared in-process bus. Clone it to share; create endpoints with [`VirtualBus::node`].
///
/// A frame sent by one node reaches every other node whose filters accept it (never the
/// sender itself, like a SocketCAN socket without `recv_own_msgs`).
#[derive(Clone)]
pub struct VirtualBus {
    inner: Arc<BusInner>,
}

struct BusInner {
    name: String,
    clock: Arc<dyn Clock>,
    state: Mutex<BusState>,
}

struct BusState {
    nodes: Vec<Weak<NodeInner>>,
    faults: FaultConfig,
    rng: SplitMix64,
    stats: BusStats,
}

struct NodeInner {
    name: String,
    queue: Mutex<NodeQueue>,
    ready: Condvar,
}

struct NodeQueue {
    frames: VecDeque<(Duration, Frame)>,
    filters: Vec<IdFilter>,
    capacity: usize,
    received: u64,
    overflowed: u64,
    /// Receivers blocked in [`CanTransport::recv_timeout`] on this queue. A
    /// sender wakes the node only when one waits: a wake-up is a system call,
    /// and on a virtual clock nobody ever waits.
    waiting: usize,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl VirtualBus {
    /// A bus on the system clock.
    #[must_use]
    pub fn new(name: &str) -> Self {
        Self::with_clock(name, Arc::new(SystemClock::new()))
    }

    /// A bus whose delays and timestamps follow `clock`. On a virtual clock, receiving never
    /// blocks.
    #[must_use]
    pub fn with_clock(name: &str, clock: Arc<dyn Clock>) -> Self {
        Self {
            inner: Arc::new(BusInner {
                name: name.to_owned(),
                clock,
                state: Mutex::new(BusState {
                    nodes: Vec::new(),
                    faults: FaultConfig::NONE,
                    rng: SplitMix64::new(0),
                    stats: BusStats::default(),
                }),
            }),
        }
    }

    /// The bus name.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.inner.name
    }

    /// A new endpoint on this bus with the default queue capacity.
    #[must_use]
    pub fn node(&self, name: &str) -> VirtualNode {
        self.node_with_capacity(name, DEFAULT_QUEUE_CAPACITY)
    }

    /// A new endpoint whose receive queue holds at most `capacity` frames.
    #[must_use]
    pub fn node_with_capacity(&self, name: &str, capacity: usize) -> VirtualNode {
        let node = Arc::new(NodeInner {
            name: format!("{}/{name}", self.inner.name),
            queue: Mutex::new(NodeQueue {
                frames: VecDeque::new(),
                filters: Vec::new(),
                capacity: capacity.max(1),
                received: 0,
                overflowed: 0,
                waiting: 0,
            }),
            ready: Condvar::new(),
        });
        let mut st = lock(&self.inner.state);
        st.nodes.retain(|w| w.strong_count() > 0);
        st.nodes.push(Arc::downgrade(&node));
        VirtualNode {
            node,
            bus: Arc::clone(&self.inner),
        }
    }

    /// Replace the fault configuration (and reseed the fault generator).
    pub fn set_faults(&self, faults: FaultConfig) {
        let mut st = lock(&self.inner.state);
        st.rng = SplitMix64::new(faults.seed);
        st.faults = faults;
    }

    /// The current fault configuration.
    #[must_use]
    pub fn faults(&self) -> FaultConfig {
        lock(&self.inner.state).faults
    }

    /// Counters since the bus was created.
    #[must_use]
    pub fn stats(&self) -> BusStats {
        lock(&self.inner.state).stats
    }
}

impl fmt::Debug for VirtualBus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("VirtualBus")
            .field("name", &self.inner.name)
            .field("stats", &self.stats())
            .finish_non_exhaustive()
    }
}

/// Per-node counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NodeStats {
    /// Frames taken from the queue by `recv`.
    pub received: u64,
    /// Frames dropped because the queue was full.
    pub overflowed: u64,
    /// Frames waiting in the queue.
    pub queued: usize,
}

/// One endpoint on a [`VirtualBus`]; implements [`CanTransport`].
pub struct VirtualNode {
    node: Arc<NodeInner>,
    bus: Arc<BusInner>,
}

impl VirtualNode {
    /// Counters for this node.
    #[must_use]
    pub fn stats(&self) -> NodeStats {
        let q = lock(&self.node.queue);
        NodeStats {
            received: q.received,
            overflowed: q.overflowed,
            queued: q.frames.len(),
        }
    }

    /// The bus this node is on.
    #[must_use]
    pub fn bus(&self) -> VirtualBus {
        VirtualBus {
            inner: Arc::clone(&self.bus),
        }
    }

    fn pop_ready(&self, q: &mut NodeQueue, now: Duration) -> Option<Frame> {
        match q.frames.front() {
            Some((at, _)) if *at <= now => {
                q.received += 1;
                q.frames.pop_front().map(|(_, f)| f)
            }
            _ => None,
        }
    }
}

impl fmt::Debug for VirtualNode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("VirtualNode")
            .field("name", &self.node.name)
            .field("stats", &self.stats())
            .finish()
    }
}

impl CanTransport for VirtualNode {
    fn send(&self, frame: &Frame) -> Result<()> {
        let now = self.bus.clock.now();
        let mut st = lock(&self.bus.state);
        st.stats.sent += 1;
        let faults = st.faults;
        if faults.loss > 0.0 && st.rng.next_f64() < faults.loss {
            st.stats.lost += 1;
            return Ok(());
        }
        let mut frame = *frame;
        if faults.corruption > 0.0 && st.rng.next_f64() < faults.corruption && !frame.is_empty() {
            let bit = usize::try_from(st.rng.next_u64() % 64).unwrap_or(0);
            frame = frame.with_bit_flipped(bit);
            st.stats.corrupted += 1;
        }
        let at = now + faults.delay;
        let mut delivered = 0;
        let mut overflowed = 0;
        let mut wake = Vec::new();
        st.nodes.retain(|w| w.strong_count() > 0);
        for peer in st.nodes.iter().filter_map(Weak::upgrade) {
            if Arc::ptr_eq(&peer, &self.node) {
                continue;
            }
            let mut q = lock(&peer.queue);
            if !passes(&q.filters, frame.id()) {
                continue;
            }
            if q.frames.len() >= q.capacity {
                q.overflowed += 1;
                overflowed += 1;
                continue;
            }
            q.frames.push_back((at, frame));
            delivered += 1;
            let waiting = q.waiting > 0;
            drop(q);
            if waiting {
                wake.push(peer);
            }
        }
        st.stats.delivered += delivered;
        st.stats.overflowed += overflowed;
        // Wake the receivers after letting go of the bus, so that a sender preempted while
        // waking them does not hold up every other sender on the bus.
        drop(st);
        for peer in wake {
            peer.ready.notify_all();
        }
        Ok(())
    }

    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Frame>> {
        let mut q = lock(&self.node.queue);
        if self.bus.clock.is_virtual() {
            let now = self.bus.clock.now();
            return Ok(self.pop_ready(&mut q, now));
        }
        let deadline = Instant::now() + timeout;
        loop {
            let now = self.bus.clock.now();
            if let Some(f) = self.pop_ready(&mut q, now) {
                return Ok(Some(f));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            // Wake for the head frame's delivery time if it is delayed, else for new frames.
            let wait = match q.frames.front() {
                Some((at, _)) => left.min(at.saturating_sub(now)),
                None => left,
            };
            q.waiting += 1;
            q = self
                .node
                .ready
                .wait_timeout(q, wait)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
            q.waiting -= 1;
        }
    }

    fn set_filters(&self, filters: &[IdFilter]) -> Result<()> {
        let mut q = lock(&self.node.queue);
        q.filters = filters.to_vec();
        // Frames already queued that the new filters reject are dropped, as the kernel
        // would never have queued them.
        let filters = q.filters.clone();
        q.frames.retain(|(_, f)| passes(&filters, f.id()));
        Ok(())
    }

    fn name(&self) -> &str {
        &self.node.name
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;
    use crate::clock::VirtualClock;

    fn f(id: u16, b: u8) -> Frame {
        Frame::standard8(id, [b, 0, 0, 0, 0, 0, 0, 0])
    }

    #[test]
    fn broadcast_to_others_not_self() {
        let bus = VirtualBus::new("t");
        let a = bus.node("a");
        let b = bus.node("b");
        let c = bus.node("c");
        a.send(&f(0x100, 1)).unwrap();
        assert_eq!(b.try_recv().unwrap(), Some(f(0x100, 1)));
        assert_eq!(c.try_recv().unwrap(), Some(f(0x100, 1)));
        assert_eq!(a.try_recv().unwrap(), None);
        assert_eq!(bus.stats().delivered, 2);
    }

    #[test]
    fn filters_select_ids() {
        let bus = VirtualBus::new("t");
        let a = bus.node("a");
        let b = bus.node("b");
        b.set_filters(&[IdFilter::exact(0x200)]).unwrap();
        a.send(&f(0x100, 1)).unwrap();
        a.send(&f(0x200, 2)).unwrap();
        assert_eq!(b.try_recv().unwrap(), Some(f(0x200, 2)));
        assert_eq!(b.try_recv().unwrap(), None);
    }

    #[test]
    fn recv_times_out_on_real_clock() {
        let bus = VirtualBus::new("t");
        let a = bus.node("a");
        assert_eq!(a.recv_timeout(Duration::from_millis(2)).unwrap(), None);
    }

    #[test]
    fn loss_is_seeded_and_counted() {
        let run = |seed| {
            let bus = VirtualBus::new("t");
            bus.set_faults(FaultConfig {
                loss: 0.5,
                seed,
                ..FaultConfig::NONE
            });
            let a = bus.node("a");
            let b = bus.node("b");
            let mut got = Vec::new();
            for i in 0..100u8 {
                a.send(&f(0x1, i)).unwrap();
                if let Some(fr) = b.try_recv().unwrap() {
                    got.push(fr.data()[0]);
                }
            }
            (got, bus.stats())
        };
        let (g1, s1) = run(7);
        let (g2, _) = run(7);
        assert_eq!(g1, g2);
        assert_eq!(s1.lost + s1.delivered, 100);
        assert!(s1.lost > 20 && s1.lost < 80, "{s1:?}");
    }

    #[test]
    fn corruption_flips_one_bit() {
        let bus = VirtualBus::new("t");
        bus.set_faults(FaultConfig {
            corruption: 1.0,
            ..FaultConfig::NONE
        });
        let a = bus.node("a");
        let b = bus.node("b");
        a.send(&Frame::standard8(0x1, [0; 8])).unwrap();
        let got = b.try_recv().unwrap().unwrap();
        let ones: u32 = got.data().iter().map(|x| x.count_ones()).sum();
        assert_eq!(ones, 1);
        assert_eq!(bus.stats().corrupted, 1);
    }

    #[test]
    fn delay_follows_the_virtual_clock() {
        let clock = VirtualClock::new();
        let bus = VirtualBus::with_clock("t", Arc::new(clock.clone()));
        bus.set_faults(FaultConfig {
            delay: Duration::from_millis(3),
            ..FaultConfig::NONE
        });
        let a = bus.node("a");
        let b = bus.node("b");
        a.send(&f(0x1, 9)).unwrap();
        assert_eq!(b.recv_timeout(Duration::from_secs(1)).unwrap(), None);
        clock.advance(Duration::from_millis(3));
        assert_eq!(b.try_recv().unwrap(), Some(f(0x1, 9)));
    }

    #[test]
    fn full_queue_drops_and_counts() {
        let bus = VirtualBus::new("t");
        let a = bus.node("a");
        let b = bus.node_with_capacity("b", 2);
        for i in 0..5 {
            a.send(&f(0x1, i)).unwrap();
        }
        assert_eq!(b.stats().overflowed, 3);
        assert_eq!(b.try_recv().unwrap(), Some(f(0x1, 0)));
    }
}
