//! CAN frames for the Piper and Tracer codecs, and candump log lines.

use momastage_can::Frame;
use momastage_can::candump;
use momastage_piper::protocol as piper;
use momastage_tracer::protocol as tracer;

/// A frame from fuzz bytes: identifier (two bytes, big-endian, masked to 11
/// bits), length (one byte, modulo 9), up to eight payload bytes; then one
/// optional byte choosing the codec options. `None` below three bytes.
fn frame(data: &[u8]) -> Option<(Frame, u8)> {
    let [hi, lo, len, rest @ ..] = data else {
        return None;
    };
    let mut bytes = [0u8; 8];
    for (b, d) in bytes.iter_mut().zip(rest) {
        *b = *d;
    }
    let options = rest.get(8).copied().unwrap_or(0);
    let frame = Frame::standard_short(u16::from_be_bytes([*hi, *lo]), bytes, len % 9);
    Some((frame, options))
}

/// Codec options from one byte: bits 0–2 pick the acceleration units and
/// the feedback-switch encoding, bits 3–4 and 5–6 the identifier offsets.
fn piper_options(selector: u8) -> piper::ProtocolOptions {
    let unit = |bit: u8| {
        if selector & bit == 0 {
            piper::AccelUnit::CentiRadPerS2
        } else {
            piper::AccelUnit::MilliRadPerS2
        }
    };
    let offset = |shift: u8| match (selector >> shift) & 3 {
        1 => piper::IdOffset::Plus10,
        2 => piper::IdOffset::Plus20,
        _ => piper::IdOffset::None,
    };
    piper::ProtocolOptions {
        joint_accel_set_unit: unit(1),
        joint_accel_reply_unit: unit(2),
        feedback_switch: if selector & 4 == 0 {
            piper::FeedbackSwitchEncoding::EnableIs02
        } else {
            piper::FeedbackSwitchEncoding::EnableIs01
        },
        control_id_offset: offset(3),
        feedback_id_offset: offset(5),
        ..piper::ProtocolOptions::default()
    }
}

/// When `frame` decodes as `what`, the value re-encodes to a frame that
/// decodes to the same value.
fn round_trip<T: PartialEq + std::fmt::Debug, D, E: std::fmt::Display>(
    what: &str,
    frame: &Frame,
    decode: impl Fn(&Frame) -> Result<T, D>,
    encode: impl Fn(&T) -> Result<Frame, E>,
) {
    if let Ok(value) = decode(frame) {
        let again = encode(&value)
            .unwrap_or_else(|e| panic!("decoded {what} {value:?} from {frame:?} re-encodes: {e}"));
        let back = decode(&again);
        assert_eq!(back.as_ref().ok(), Some(&value), "{frame:?} → {again:?}");
    }
}

/// A Piper frame: whatever decodes as a command or as feedback re-encodes to
/// a frame that decodes to the same value.
///
/// # Panics
/// When decoding panics or the round trip fails.
pub fn check_piper_frame(data: &[u8]) {
    let Some((frame, selector)) = frame(data) else {
        return;
    };
    let codec = piper::Codec::new(piper_options(selector));
    round_trip(
        "command",
        &frame,
        |f| codec.decode_command(f),
        |c| codec.encode_command(c),
    );
    round_trip(
        "feedback",
        &frame,
        |f| codec.decode_feedback(f),
        |c| codec.encode_feedback(c),
    );
}

/// A Tracer frame: the same round trip as [`check_piper_frame`].
///
/// # Panics
/// When decoding panics or the round trip fails.
pub fn check_tracer_frame(data: &[u8]) {
    let Some((frame, selector)) = frame(data) else {
        return;
    };
    let codec = tracer::Codec::new(tracer::ProtocolOptions {
        control_frame_dlc: if selector & 1 == 0 {
            tracer::ShortFrameDlc::Eight
        } else {
            tracer::ShortFrameDlc::One
        },
        ..tracer::ProtocolOptions::default()
    });
    round_trip(
        "command",
        &frame,
        |f| codec.decode_command(f),
        |c| codec.encode_command(c),
    );
    round_trip(
        "feedback",
        &frame,
        |f| codec.decode_feedback(f),
        |c| codec.encode_feedback(c),
    );
}

/// One candump log line: a line that parses prints (as the recorder writes
/// it) to a line that parses to the same entry, the timestamp cut to the
/// microseconds the log format keeps.
///
/// # Panics
/// When parsing panics or the round trip fails.
pub fn check_candump_line(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(Some(entry)) = candump::parse_line(text, 1) else {
        return;
    };
    let printed = entry.to_string();
    let back = candump::parse_line(&printed, 1)
        .unwrap_or_else(|e| panic!("printed line {printed:?} parses: {e}"))
        .unwrap_or_else(|| panic!("printed line {printed:?} is an entry"));
    let micros = std::time::Duration::new(
        entry.timestamp.as_secs(),
        entry.timestamp.subsec_micros() * 1000,
    );
    assert_eq!(back.frame, entry.frame, "{text:?} → {printed:?}");
    assert_eq!(back.interface, entry.interface, "{text:?} → {printed:?}");
    assert_eq!(back.timestamp, micros, "{text:?} → {printed:?}");
}
