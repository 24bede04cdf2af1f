//! Big-endian byte helpers and unit scaling shared by the encoders and decoders.

use std::f64::consts::PI;

use super::ProtocolError;

/// 0.001° steps per radian.
pub const MDEG_PER_RAD: f64 = 180_000.0 / PI;
/// 0.1° steps per radian.
pub const DDEG_PER_RAD: f64 = 1_800.0 / PI;
/// 0.001 mm (µm) steps per metre.
pub const UM_PER_M: f64 = 1_000_000.0;
/// Steps of 0.001 per unit.
pub const MILLI: f64 = 1_000.0;
/// Steps of 0.1 per unit.
pub const DECI: f64 = 10.0;

pub fn be_i32(d: &[u8; 8], at: usize) -> i32 {
    i32::from_be_bytes([d[at], d[at + 1], d[at + 2], d[at + 3]])
}
pub fn be_i16(d: &[u8; 8], at: usize) -> i16 {
    i16::from_be_bytes([d[at], d[at + 1]])
}
pub fn be_u16(d: &[u8; 8], at: usize) -> u16 {
    u16::from_be_bytes([d[at], d[at + 1]])
}
pub fn put_i32(d: &mut [u8; 8], at: usize, v: i32) {
    d[at..at + 4].copy_from_slice(&v.to_be_bytes());
}
pub fn put_i16(d: &mut [u8; 8], at: usize, v: i16) {
    d[at..at + 2].copy_from_slice(&v.to_be_bytes());
}
pub fn put_u16(d: &mut [u8; 8], at: usize, v: u16) {
    d[at..at + 2].copy_from_slice(&v.to_be_bytes());
}

/// `round(value · steps_per_unit)` as an integer field, or a typed error when the value is
/// not finite or does not fit the field.
pub fn to_steps<T: TryFrom<i64>>(
    value: f64,
    steps_per_unit: f64,
    field: &'static str,
) -> Result<T, ProtocolError> {
    let scaled = (value * steps_per_unit).round();
    if !scaled.is_finite() || scaled.abs() > 9.0e15 {
        return Err(ProtocolError::OutOfRange { field, value });
    }
    // In range of i64 (checked above); the cast is exact for integral floats this small.
    #[allow(clippy::cast_possible_truncation, reason = "range checked above")]
    let as_int = scaled as i64;
    T::try_from(as_int).map_err(|_| ProtocolError::OutOfRange { field, value })
}

/// An integer field back to SI units.
pub fn from_steps(raw: impl Into<f64>, steps_per_unit: f64) -> f64 {
    raw.into() / steps_per_unit
}
