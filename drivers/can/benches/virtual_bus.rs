//! Virtual bus throughput: one sender, two receivers (the shape of an arm bus with a driver
//! and a logger), and the candump parser.

#![allow(clippy::unwrap_used, reason = "benchmark set-up")]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use momastage_can::candump::parse_line;
use momastage_can::{CanTransport, Frame, VirtualBus};

fn bench(c: &mut Criterion) {
    let bus = VirtualBus::new("bench");
    let tx = bus.node("tx");
    let a = bus.node("a");
    let b = bus.node("b");
    let f = Frame::standard8(0x2A5, [0x00, 0x01, 0x5F, 0x90, 0xFF, 0xFF, 0xFA, 0x24]);
    let mut g = c.benchmark_group("can");
    g.throughput(Throughput::Elements(100));
    g.bench_function("virtual bus send + 2 receives (per frame)", |bench| {
        bench.iter(|| {
            for _ in 0..100 {
                tx.send(black_box(&f)).unwrap();
                black_box(a.try_recv().unwrap());
                black_box(b.try_recv().unwrap());
            }
        });
    });
    g.throughput(Throughput::Elements(1));
    g.bench_function("candump parse line", |bench| {
        bench.iter(|| {
            black_box(
                parse_line(
                    black_box("(1436509052.249713) can0 2A5#0001ADB0FFFFF448"),
                    1,
                )
                .unwrap(),
            )
        });
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
