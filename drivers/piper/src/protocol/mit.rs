//! MIT ("high-follow") joint control, 0x15A-0x15F: five quantised fields and a check nibble.

use super::ProtocolError;

/// One MIT command for one joint, in SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointMit {
    /// Joint 1..=6.
    pub joint: u8,
    /// Target position, rad (−12.5..12.5).
    pub position: f64,
    /// Target velocity, rad/s (−45..45).
    pub velocity: f64,
    /// Position gain (0..500). Reference value 10.
    pub kp: f64,
    /// Velocity gain (−5..5). Reference value 0.8.
    pub kd: f64,
    /// Feed-forward torque, N·m (±[`MitRanges::torque`]). The vendor Q&A says the motor
    /// applies four times the commanded torque.
    pub torque: f64,
}

/// The quantisation ranges of the MIT fields.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MitRanges {
    /// Position range, rad.
    pub position: (f64, f64),
    /// Velocity range, rad/s.
    pub velocity: (f64, f64),
    /// kp range.
    pub kp: (f64, f64),
    /// kd range.
    pub kd: (f64, f64),
    /// Torque range, N·m.
    pub torque: (f64, f64),
}

impl MitRanges {
    /// The SDK's ranges with a torque limit of ±`limit` N·m.
    #[must_use]
    pub const fn with_torque_limit(limit: f64) -> Self {
        Self {
            position: (-12.5, 12.5),
            velocity: (-45.0, 45.0),
            kp: (0.0, 500.0),
            kd: (-5.0, 5.0),
            torque: (-limit, limit),
        }
    }
}

/// A decoded value re-encodes to its own code only if float error is absorbed before the
/// truncation; this is a millionth of a step.
const STEP_EPSILON: f64 = 1e-6;

/// `trunc((x − min)·(2^bits − 1)/(max − min))`, the SDK's quantiser.
pub(crate) fn quantize(
    x: f64,
    (min, max): (f64, f64),
    bits: u32,
    field: &'static str,
) -> Result<u16, ProtocolError> {
    if !x.is_finite() || x < min || x > max {
        return Err(ProtocolError::OutOfRange { field, value: x });
    }
    let steps = f64::from((1u32 << bits) - 1);
    let q = ((x - min) * steps / (max - min) + STEP_EPSILON).trunc();
    // 0 <= q <= steps < 2^16, checked by the range test above.
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        reason = "range checked above"
    )]
    let q = q.min(steps) as u16;
    Ok(q)
}

/// The inverse of [`quantize`]. The result is kept within `min..=max`: for some ranges the
/// top code would otherwise come back one rounding error above `max`, which [`quantize`]
/// refuses. (`max`/`min` rather than `clamp`, which panics on a range from bad options.)
pub(crate) fn dequantize(q: u16, (min, max): (f64, f64), bits: u32) -> f64 {
    let steps = f64::from((1u32 << bits) - 1);
    (f64::from(q) * (max - min) / steps + min).max(min).min(max)
}

pub(crate) fn check_nibble(d: &[u8; 8]) -> u8 {
    (d[0] ^ d[1] ^ d[2] ^ d[3] ^ d[4] ^ d[5] ^ d[6]) & 0x0F
}

pub(crate) fn encode(m: &JointMit, r: &MitRanges) -> Result<[u8; 8], ProtocolError> {
    let pos = quantize(m.position, r.position, 16, "mit.position")?;
    let vel = quantize(m.velocity, r.velocity, 12, "mit.velocity")?;
    let kp = quantize(m.kp, r.kp, 12, "mit.kp")?;
    let kd = quantize(m.kd, r.kd, 12, "mit.kd")?;
    let t = quantize(m.torque, r.torque, 8, "mit.torque")?;
    let [p0, p1] = pos.to_be_bytes();
    // Bit packing of 12-bit fields; every shift result fits in a byte after masking.
    #[allow(clippy::cast_possible_truncation, reason = "masked to 8 bits")]
    let mut d = [
        p0,
        p1,
        (vel >> 4) as u8,
        (((vel & 0x0F) << 4) | (kp >> 8)) as u8,
        (kp & 0xFF) as u8,
        (kd >> 4) as u8,
        (((kd & 0x0F) << 4) | (t >> 4)) as u8,
        ((t & 0x0F) << 4) as u8,
    ];
    d[7] |= check_nibble(&d);
    Ok(d)
}

pub(crate) fn decode(
    joint: u8,
    id: u16,
    d: &[u8; 8],
    r: &MitRanges,
) -> Result<JointMit, ProtocolError> {
    let expected = check_nibble(d);
    let got = d[7] & 0x0F;
    if expected != got {
        return Err(ProtocolError::Checksum { id, expected, got });
    }
    let pos = u16::from_be_bytes([d[0], d[1]]);
    let vel = (u16::from(d[2]) << 4) | (u16::from(d[3]) >> 4);
    let kp = ((u16::from(d[3]) & 0x0F) << 8) | u16::from(d[4]);
    let kd = (u16::from(d[5]) << 4) | (u16::from(d[6]) >> 4);
    let t = ((u16::from(d[6]) & 0x0F) << 4) | (u16::from(d[7]) >> 4);
    Ok(JointMit {
        joint,
        position: dequantize(pos, r.position, 16),
        velocity: dequantize(vel, r.velocity, 12),
        kp: dequantize(kp, r.kp, 12),
        kd: dequantize(kd, r.kd, 12),
        torque: dequantize(t, r.torque, 8),
    })
}
