//! Classic CAN frames and identifier filters: plain values, no I/O.

use std::fmt;

use crate::error::{CanError, Result};

/// Largest standard (11-bit) identifier.
pub const MAX_STANDARD_ID: u32 = 0x7FF;
/// Largest extended (29-bit) identifier.
pub const MAX_EXTENDED_ID: u32 = 0x1FFF_FFFF;

/// An 11-bit standard or 29-bit extended CAN identifier.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CanId {
    raw: u32,
    extended: bool,
}

impl CanId {
    /// A standard 11-bit identifier.
    ///
    /// # Errors
    /// [`CanError::IdOutOfRange`] above 0x7FF.
    pub fn standard(id: u16) -> Result<Self> {
        if u32::from(id) > MAX_STANDARD_ID {
            return Err(CanError::IdOutOfRange {
                id: id.into(),
                bits: 11,
            });
        }
        Ok(Self {
            raw: id.into(),
            extended: false,
        })
    }

    /// A standard identifier from a protocol constant; bits above the eleventh are dropped.
    /// Meant for `const` tables of known-good identifiers.
    #[must_use]
    pub const fn standard_masked(id: u16) -> Self {
        Self {
            raw: (id as u32) & MAX_STANDARD_ID,
            extended: false,
        }
    }

    /// An extended 29-bit identifier.
    ///
    /// # Errors
    /// [`CanError::IdOutOfRange`] above 0x1FFF_FFFF.
    pub fn extended(id: u32) -> Result<Self> {
        if id > MAX_EXTENDED_ID {
            return Err(CanError::IdOutOfRange { id, bits: 29 });
        }
        Ok(Self {
            raw: id,
            extended: true,
        })
    }

    /// The numeric identifier without flags.
    #[must_use]
    pub const fn raw(self) -> u32 {
        self.raw
    }

    /// Whether this is a 29-bit identifier.
    #[must_use]
    pub const fn is_extended(self) -> bool {
        self.extended
    }

    /// The identifier as a standard ID, if it is one.
    #[must_use]
    pub const fn as_standard(self) -> Option<u16> {
        if self.extended {
            None
        } else {
            // Standard ids are at most 0x7FF, so this never truncates.
            Some(self.raw as u16)
        }
    }
}

impl fmt::Debug for CanId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

impl fmt::Display for CanId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.extended {
            write!(f, "{:08X}", self.raw)
        } else {
            write!(f, "{:03X}", self.raw)
        }
    }
}

/// A classic CAN data frame: an identifier and 0 to 8 data bytes.
///
/// Bytes past `len` are always zero, so two frames compare equal exactly when their
/// identifier and payload are equal.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    id: CanId,
    len: u8,
    data: [u8; 8],
}

impl Frame {
    /// A frame with the given identifier and payload.
    ///
    /// # Errors
    /// [`CanError::TooLong`] for more than 8 bytes.
    pub fn new(id: CanId, data: &[u8]) -> Result<Self> {
        if data.len() > 8 {
            return Err(CanError::TooLong(data.len()));
        }
        let mut buf = [0u8; 8];
        buf[..data.len()].copy_from_slice(data);
        Ok(Self {
            id,
            // At most 8, checked above.
            len: data.len() as u8,
            data: buf,
        })
    }

    /// A standard-ID frame with a full 8-byte payload, the shape every AgileX frame has.
    /// `id` is masked to 11 bits.
    #[must_use]
    pub const fn standard8(id: u16, data: [u8; 8]) -> Self {
        Self {
            id: CanId::standard_masked(id),
            len: 8,
            data,
        }
    }

    /// A standard-ID frame with a shorter payload: `data[..len]` is kept, the rest zeroed.
    /// `len` above 8 is treated as 8.
    #[must_use]
    pub fn standard_short(id: u16, data: [u8; 8], len: u8) -> Self {
        let len = len.min(8);
        let mut buf = [0u8; 8];
        buf[..usize::from(len)].copy_from_slice(&data[..usize::from(len)]);
        Self {
            id: CanId::standard_masked(id),
            len,
            data: buf,
        }
    }

    /// The identifier.
    #[must_use]
    pub const fn id(&self) -> CanId {
        self.id
    }

    /// The standard identifier, or `None` for extended frames.
    #[must_use]
    pub const fn standard_id(&self) -> Option<u16> {
        self.id.as_standard()
    }

    /// The payload (`len` bytes).
    #[must_use]
    pub fn data(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }

    /// The payload padded with zeros to 8 bytes.
    #[must_use]
    pub const fn data8(&self) -> &[u8; 8] {
        &self.data
    }

    /// Number of payload bytes (the DLC of a classic frame).
    #[must_use]
    pub const fn len(&self) -> usize {
        self.len as usize
    }

    /// Whether the payload is empty.
    #[must_use]
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// A copy with one payload bit flipped (`bit` counts from bit 0 of byte 0, modulo the
    /// payload size). A frame with no payload is returned unchanged. Used to inject corruption.
    #[must_use]
    pub fn with_bit_flipped(mut self, bit: usize) -> Self {
        if self.len == 0 {
            return self;
        }
        let bit = bit % (usize::from(self.len) * 8);
        self.data[bit / 8] ^= 1 << (bit % 8);
        self
    }
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

/// candump's compact `ID#HEX` notation.
impl fmt::Display for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}#", self.id)?;
        for b in self.data() {
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

/// An acceptance filter: a frame passes when `frame_id & mask == id & mask` and the
/// frame kind (standard or extended) matches. Same semantics as SocketCAN's `can_filter`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct IdFilter {
    /// Identifier bits to compare.
    pub id: u32,
    /// Which bits of the identifier must match.
    pub mask: u32,
    /// Whether the filter is for extended frames.
    pub extended: bool,
}

impl IdFilter {
    /// Accept exactly one standard identifier.
    #[must_use]
    pub const fn exact(id: u16) -> Self {
        Self {
            id: id as u32,
            mask: MAX_STANDARD_ID,
            extended: false,
        }
    }

    /// Accept standard identifiers that agree with `id` on the bits of `mask`.
    #[must_use]
    pub const fn masked(id: u16, mask: u16) -> Self {
        Self {
            id: id as u32,
            mask: mask as u32,
            extended: false,
        }
    }

    /// Whether `id` passes this filter.
    #[must_use]
    pub const fn matches(&self, id: CanId) -> bool {
        id.is_extended() == self.extended && (id.raw() & self.mask) == (self.id & self.mask)
    }
}

/// Whether `id` passes a filter list; an empty list accepts everything.
#[must_use]
pub fn passes(filters: &[IdFilter], id: CanId) -> bool {
    filters.is_empty() || filters.iter().any(|f| f.matches(id))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    #[test]
    fn frame_pads_and_displays() -> Result<()> {
        let f = Frame::new(CanId::standard(0x123)?, &[0xDE, 0xAD])?;
        assert_eq!(f.len(), 2);
        assert_eq!(f.data8(), &[0xDE, 0xAD, 0, 0, 0, 0, 0, 0]);
        assert_eq!(f.to_string(), "123#DEAD");
        let e = Frame::new(CanId::extended(0x1234_5678)?, &[])?;
        assert_eq!(e.to_string(), "12345678#");
        Ok(())
    }

    #[test]
    fn ids_are_range_checked() {
        assert!(CanId::standard(0x800).is_err());
        assert!(CanId::extended(0x2000_0000).is_err());
        assert!(Frame::new(CanId::standard_masked(1), &[0; 9]).is_err());
    }

    #[test]
    fn filters_follow_socketcan_semantics() {
        let f = IdFilter::masked(0x250, 0x7F0);
        assert!(f.matches(CanId::standard_masked(0x251)));
        assert!(f.matches(CanId::standard_masked(0x256)));
        assert!(!f.matches(CanId::standard_masked(0x261)));
        assert!(passes(&[], CanId::standard_masked(0x1)));
        assert!(!passes(
            &[IdFilter::exact(0x2)],
            CanId::standard_masked(0x1)
        ));
    }

    #[test]
    fn bit_flip_stays_in_payload() {
        let f = Frame::standard_short(0x10, [0; 8], 1).with_bit_flipped(9);
        assert_eq!(f.data(), &[0x02]);
    }
}
