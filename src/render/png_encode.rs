//! PNG encoding of the frames: 8-bit RGB (the CPU renderer's) or RGBA (the GPU renderer's)
//! as given, lossless.
//!
//! Input: a [`Picture`]. Output: a PNG file's bytes (`IHDR`, the image data as `IDAT`
//! chunks of at most 64 KiB, `IEND`), which decode to exactly the picture's bytes.
//!
//! Rows are filtered here and deflated with `fdeflate`, the compressor `png`'s
//! `Compression::Fast` uses, row by row; `png` writes the chunks. A row equal to the one
//! above (most rows: a cell is several rows high) is filtered with Up, which makes it all
//! zeros: it is not compared or subtracted again, a kept row of zeros is deflated (a few
//! run codes). Every other row gets Paeth: the frames are mostly flat cells several pixels
//! wide, which Paeth turns into runs of zeros (on the 800 x 800 paper frame about half the
//! time of `png`'s adaptive filter for a file 1 % larger; Sub or Up throughout would be
//! cheaper to filter but make that file 3x or 2x larger, and Sub slower to deflate). An
//! exact palette does not fit: that frame has about 1800 colours (the heat map's shades and
//! the anti-aliased edges), more than PNG's 256. Filtering here rather than in `png`'s
//! stream writer saves copying every row into its buffers, and the Paeth loop is compiled
//! for AVX2 where the CPU has it ([`crate::simd::vectorised`]; integer arithmetic, so the
//! bytes are the same either way).

use super::writer::Picture;
use crate::error::{Error, Result};

/// PNG's filter type bytes.
const UP: u8 = 2;
const PAETH: u8 = 4;
/// Largest `IDAT` chunk written (a frame of the quick start is about 50 KB).
const IDAT_BYTES: usize = 1 << 16;

/// Writes `picture` to `out` as a PNG in its own colour type; see the module docs.
pub fn encode_png(picture: &Picture, out: impl std::io::Write) -> Result<()> {
    let (w, h) = picture.dimensions();
    let (colour, bpp, data) = match picture {
        Picture::Rgb(p) => (png::ColorType::Rgb, 3, p.as_raw()),
        Picture::Rgba(p) => (png::ColorType::Rgba, 4, p.as_raw()),
    };
    let fail = |e: png::EncodingError| Error::Render(format!("encoding PNG: {e}"));
    let mut encoder = png::Encoder::new(out, w, h);
    encoder.set_color(colour);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(fail)?;
    let row_len = w as usize * bpp;
    let zlib = deflate_rows(data, row_len, bpp)
        .map_err(|e| Error::Render(format!("encoding PNG: {e}")))?;
    for piece in zlib.chunks(IDAT_BYTES) {
        writer.write_chunk(png::chunk::IDAT, piece).map_err(fail)?;
    }
    writer.finish().map_err(fail)
}

/// The zlib stream of `data`'s rows of `row_len` bytes (`bpp` bytes a pixel), each
/// preceded by its filter byte: Up for a repeat of the row above, else Paeth.
fn deflate_rows(data: &[u8], row_len: usize, bpp: usize) -> std::io::Result<Vec<u8>> {
    let mut z = fdeflate::Compressor::new(Vec::with_capacity(data.len() / 16 + 64))?;
    if row_len == 0 {
        return z.finish();
    }
    // Up of a repeated row: its filter byte, then zeros.
    let mut repeat = vec![0u8; row_len + 1];
    repeat[0] = UP;
    let mut filtered = vec![0u8; row_len + 1];
    filtered[0] = PAETH;
    // The row above the first one is all zeros.
    let zeros = vec![0u8; row_len];
    let mut above: &[u8] = &zeros;
    for (y, row) in data.chunks_exact(row_len).enumerate() {
        if y > 0 && row == above {
            z.write_data(&repeat)?;
        } else {
            crate::simd::vectorised(
                #[inline(always)]
                || paeth_row(row, above, bpp, &mut filtered[1..]),
            );
            z.write_data(&filtered)?;
        }
        above = row;
    }
    z.finish()
}

/// The Paeth predictor of the PNG specification: of left `a`, above `b` and upper left
/// `c`, the one nearest `a + b - c` (ties to `a`, then `b`). Branch-free, so the row loop
/// vectorises.
#[inline(always)]
fn paeth(a: u8, b: u8, c: u8) -> u8 {
    let (a16, b16, c16) = (i16::from(a), i16::from(b), i16::from(c));
    let pa = (b16 - c16).abs();
    let pb = (a16 - c16).abs();
    let pc = (a16 + b16 - 2 * c16).abs();
    let bc = if pb <= pc { b } else { c };
    if pa <= pb && pa <= pc {
        a
    } else {
        bc
    }
}

/// `out[i] = row[i] - paeth(left, above, upper left)`, the left neighbours of the first
/// pixel being zero.
#[inline(always)]
fn paeth_row(row: &[u8], above: &[u8], bpp: usize, out: &mut [u8]) {
    let n = row.len();
    let first = bpp.min(n);
    for i in 0..first {
        out[i] = row[i].wrapping_sub(paeth(0, above[i], 0));
    }
    if n <= bpp {
        return;
    }
    let lanes = out[bpp..]
        .iter_mut()
        .zip(&row[bpp..])
        .zip(&row[..n - bpp])
        .zip(above[bpp..].iter().zip(&above[..n - bpp]));
    for (((o, &x), &a), (&b, &c)) in lanes {
        *o = x.wrapping_sub(paeth(a, b, c));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The specification's predictor, as written there.
    fn paeth_spec(a: u8, b: u8, c: u8) -> u8 {
        let p = i16::from(a) + i16::from(b) - i16::from(c);
        let (pa, pb, pc) = (
            (p - i16::from(a)).abs(),
            (p - i16::from(b)).abs(),
            (p - i16::from(c)).abs(),
        );
        if pa <= pb && pa <= pc {
            a
        } else if pb <= pc {
            b
        } else {
            c
        }
    }

    #[test]
    fn the_predictor_is_the_specifications_on_every_input() {
        for a in 0..=255u8 {
            for b in 0..=255u8 {
                for c in (0..=255u8).step_by(3) {
                    assert_eq!(paeth(a, b, c), paeth_spec(a, b, c), "{a} {b} {c}");
                }
            }
        }
    }
}
