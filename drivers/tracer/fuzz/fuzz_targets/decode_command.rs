//! Any identifier, length and payload: decoding must not panic, and whatever decodes must
//! re-encode to a frame that decodes to the same value.

#![no_main]

use libfuzzer_sys::fuzz_target;
use momastage_can::Frame;
use momastage_tracer::protocol::Codec;

fuzz_target!(|data: &[u8]| {
    if data.len() < 3 {
        return;
    }
    let id = u16::from_be_bytes([data[0], data[1]]) & 0x7FF;
    let len = data[2] % 9;
    let mut bytes = [0u8; 8];
    for (b, d) in bytes.iter_mut().zip(&data[3..]) {
        *b = *d;
    }
    let codec = Codec::default();
    let frame = Frame::standard_short(id, bytes, len);
    if let Ok(v) = codec.decode_command(&frame) {
        let again = codec
            .encode_command(&v)
            .expect("a decoded value re-encodes");
        assert_eq!(
            codec
                .decode_command(&again)
                .expect("re-encoded frame decodes"),
            v
        );
    }
});
