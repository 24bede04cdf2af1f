//! Encode + decode throughput of the Tracer codec over one 20 ms cycle of base traffic.

#![allow(clippy::unwrap_used, reason = "benchmark set-up")]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use momastage_can::Frame;
use momastage_tracer::protocol::{Codec, Command};

fn bench(c: &mut Criterion) {
    let codec = Codec::default();
    let frames = [
        Frame::standard8(0x211, [0x00, 0x01, 0x00, 0xF6, 0x01, 0x02, 0x00, 0x2A]),
        Frame::standard8(0x221, [0x04, 0xB0, 0x03, 0x11, 0, 0, 0, 0]),
        Frame::standard8(0x231, [0x00, 0x01, 0x00, 0, 0, 0, 0, 0x03]),
        Frame::standard8(0x251, [0x05, 0xDC, 0x00, 0x19, 0xFF, 0xFF, 0xFC, 0x18]),
        Frame::standard8(0x252, [0x05, 0xDC, 0x00, 0x19, 0xFF, 0xFF, 0xFC, 0x18]),
        Frame::standard8(0x311, [0x00, 0x00, 0x30, 0x39, 0xFF, 0xFF, 0xFE, 0x0C]),
    ];
    let mut g = c.benchmark_group("tracer_codec");
    g.throughput(Throughput::Elements(frames.len() as u64));
    g.bench_function("feedback decode+encode (per frame)", |b| {
        b.iter(|| {
            for f in &frames {
                let fb = codec.decode_feedback(black_box(f)).unwrap();
                black_box(codec.encode_feedback(&fb).unwrap());
            }
        });
    });
    g.throughput(Throughput::Elements(1));
    g.bench_function("motion command encode+decode", |b| {
        b.iter(|| {
            let f = codec
                .encode_command(black_box(&Command::Motion {
                    linear: 0.5,
                    angular: -0.3,
                }))
                .unwrap();
            black_box(codec.decode_command(&f).unwrap());
        });
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
