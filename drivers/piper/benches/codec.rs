//! Encode + decode throughput of the Piper codec over one 200 Hz cycle of the arm's traffic
//! (the 20 frame kinds it streams) and the host's joint command batch.

#![allow(clippy::unwrap_used, reason = "benchmark set-up")]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use momastage_can::Frame;
use momastage_piper::protocol::{Codec, Command, Feedback, JointPair, ModeCtrl, MoveMode};

fn traffic(c: &Codec) -> (Vec<Frame>, Vec<Command>) {
    let mut frames = Vec::new();
    let mut id_bytes = |id: u16, b: [u8; 8]| frames.push(Frame::standard8(id, b));
    id_bytes(0x2A1, [0x01, 0x00, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00]);
    for id in 0x2A2..=0x2A7 {
        id_bytes(id, [0x00, 0x01, 0x5F, 0x90, 0xFF, 0xFF, 0xFA, 0x24]);
    }
    id_bytes(0x2A8, [0x00, 0x01, 0x13, 0x00, 0xFE, 0x0C, 0xC0, 0x00]);
    for id in 0x251..=0x256 {
        id_bytes(id, [0x05, 0xDC, 0xF8, 0x30, 0x00, 0x01, 0x5F, 0x90]);
    }
    for id in 0x261..=0x266 {
        id_bytes(id, [0x00, 0xF5, 0x00, 0x23, 0xFB, 0x40, 0x04, 0xD2]);
    }
    let cmds = vec![
        Command::ModeCtrl(ModeCtrl::can_command(MoveMode::J, 50)),
        Command::JointCtrl {
            pair: JointPair::J12,
            first: 0.5,
            second: -0.25,
        },
        Command::JointCtrl {
            pair: JointPair::J34,
            first: -1.0,
            second: 0.75,
        },
        Command::JointCtrl {
            pair: JointPair::J56,
            first: 0.1,
            second: 0.2,
        },
    ];
    // Sanity: everything decodes and encodes.
    for f in &frames {
        c.decode_feedback(f).unwrap();
    }
    (frames, cmds)
}

fn bench(crit: &mut Criterion) {
    let codec = Codec::default();
    let (frames, cmds) = traffic(&codec);
    let fbs: Vec<Feedback> = frames
        .iter()
        .map(|f| codec.decode_feedback(f).unwrap())
        .collect();

    let mut g = crit.benchmark_group("piper_codec");
    g.throughput(Throughput::Elements(frames.len() as u64));
    g.bench_function("feedback decode+encode (per frame)", |b| {
        b.iter(|| {
            for f in &frames {
                let fb = codec.decode_feedback(black_box(f)).unwrap();
                black_box(codec.encode_feedback(&fb).unwrap());
            }
        });
    });
    g.bench_function("feedback decode only", |b| {
        b.iter(|| {
            for f in &frames {
                black_box(codec.decode_feedback(black_box(f)).unwrap());
            }
        });
    });
    g.throughput(Throughput::Elements(fbs.len() as u64));
    g.bench_function("feedback encode only", |b| {
        b.iter(|| {
            for fb in &fbs {
                black_box(codec.encode_feedback(black_box(fb)).unwrap());
            }
        });
    });
    g.throughput(Throughput::Elements(cmds.len() as u64));
    g.bench_function("command encode+decode (per frame)", |b| {
        b.iter(|| {
            for c in &cmds {
                let f = codec.encode_command(black_box(c)).unwrap();
                black_box(codec.decode_command(&f).unwrap());
            }
        });
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
