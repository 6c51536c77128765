//! Little-endian CDR (OMG XCDR1, the encoding ROS 2's default middleware puts on the wire
//! and rosbag2 stores), written by hand for the few message types `run.mcap` carries.
//!
//! Input: primitives, strings and sequence lengths, in field order. Output: the serialised
//! message, starting with the 4-byte encapsulation header `00 01 00 00` (CDR_LE).
//!
//! Invariants (the rules a ROS 2 reader checks):
//! - every primitive is aligned to its own size (1, 4 or 8 bytes) counted from the end of
//!   the encapsulation header, padding with zero bytes;
//! - a string is a `u32` length that counts the terminating NUL, the UTF-8 bytes, then NUL;
//! - a sequence (`T[]`) is a `u32` element count followed by the elements; a fixed array
//!   has no count.

/// The encapsulation header of little-endian plain CDR.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// A CDR message being written; [`CdrWriter::finish`] hands back its bytes.
#[derive(Clone, Debug)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> CdrWriter {
        CdrWriter::new()
    }
}

impl CdrWriter {
    /// An empty message (the encapsulation header only).
    pub fn new() -> CdrWriter {
        CdrWriter::with_capacity(64)
    }

    /// An empty message with room for `bytes` bytes of payload.
    pub fn with_capacity(bytes: usize) -> CdrWriter {
        let mut buf = Vec::with_capacity(bytes + CDR_LE_HEADER.len());
        buf.extend_from_slice(&CDR_LE_HEADER);
        CdrWriter { buf }
    }

    /// Pads with zeros so that the next byte's offset (after the header) is a multiple of
    /// `n`.
    fn align(&mut self, n: usize) {
        let offset = self.buf.len() - CDR_LE_HEADER.len();
        let pad = (n - offset % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// Appends a primitive's little-endian bytes at its own alignment.
    fn put<const N: usize>(&mut self, bytes: [u8; N]) -> &mut CdrWriter {
        self.align(N);
        self.buf.extend_from_slice(&bytes);
        self
    }

    /// A `uint8`.
    pub fn u8(&mut self, v: u8) -> &mut CdrWriter {
        self.put([v])
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) -> &mut CdrWriter {
        self.put(v.to_le_bytes())
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) -> &mut CdrWriter {
        self.put(v.to_le_bytes())
    }

    /// A `float32`.
    pub fn f32(&mut self, v: f32) -> &mut CdrWriter {
        self.put(v.to_le_bytes())
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) -> &mut CdrWriter {
        self.put(v.to_le_bytes())
    }

    /// A `string`: length with the NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) -> &mut CdrWriter {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// The element count that starts a sequence; the elements follow.
    pub fn sequence_len(&mut self, n: usize) -> &mut CdrWriter {
        self.u32(n as u32)
    }

    /// A whole `uint8[]` or `int8[]` sequence (count, then the bytes; no alignment inside).
    pub fn byte_sequence(&mut self, bytes: &[u8]) -> &mut CdrWriter {
        self.sequence_len(bytes.len());
        self.buf.extend_from_slice(bytes);
        self
    }

    /// The serialised message.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Layouts derived by hand from the rules in the module docs.
    #[test]
    fn primitives_are_aligned_to_their_size_after_the_header() {
        let mut w = CdrWriter::new();
        w.u8(7).u32(0x0102_0304).u8(9).f64(1.0).f32(-2.0).i32(-1);
        #[rustfmt::skip]
        let expected = [
            0x00, 0x01, 0x00, 0x00,             // encapsulation: CDR_LE
            0x07, 0x00, 0x00, 0x00,             // u8 7, pad to 4
            0x04, 0x03, 0x02, 0x01,             // u32, little-endian
            0x09, 0x00, 0x00, 0x00,             // u8 9 at offset 8,
            0x00, 0x00, 0x00, 0x00,             // pad to 16
            0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf0, 0x3f, // f64 1.0 at offset 16
            0x00, 0x00, 0x00, 0xc0,             // f32 -2.0 at offset 24
            0xff, 0xff, 0xff, 0xff,             // i32 -1 at offset 28
        ];
        assert_eq!(w.finish(), expected);
    }

    #[test]
    fn strings_count_their_nul_and_realign_what_follows() {
        let mut w = CdrWriter::new();
        w.string("world").f64(0.5);
        #[rustfmt::skip]
        let expected = [
            0x00, 0x01, 0x00, 0x00,
            0x06, 0x00, 0x00, 0x00,             // length 5 + NUL
            b'w', b'o', b'r', b'l', b'd', 0x00, // bytes and NUL: offset 4..10
            0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // pad 10 -> 16
            0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xe0, 0x3f, // f64 0.5
        ];
        assert_eq!(w.finish(), expected);

        let mut empty = CdrWriter::new();
        empty.string("");
        assert_eq!(empty.finish(), [0, 1, 0, 0, 1, 0, 0, 0, 0]);
    }

    #[test]
    fn byte_sequences_have_a_count_and_no_inner_padding() {
        let mut w = CdrWriter::new();
        w.u8(1).byte_sequence(&[0xaa, 0xbb, 0xcc]).u32(5);
        #[rustfmt::skip]
        let expected = [
            0x00, 0x01, 0x00, 0x00,
            0x01, 0x00, 0x00, 0x00,             // u8, pad to 4
            0x03, 0x00, 0x00, 0x00,             // count 3
            0xaa, 0xbb, 0xcc, 0x00,             // bytes at 8..11, pad to 12
            0x05, 0x00, 0x00, 0x00,
        ];
        assert_eq!(w.finish(), expected);
    }
}
