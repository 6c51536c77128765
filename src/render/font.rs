//! A tiny built-in 5x7 bitmap font for the clock in the corner of each frame.
//!
//! Only the characters the clock needs are defined (`0-9 . - + = t s e` and space); any
//! other character draws as a blank. Each glyph is seven rows of five bits, most
//! significant bit on the left, top row first. Glyphs advance by six columns.

/// Glyph width in font pixels.
pub const GLYPH_W: u32 = 5;
/// Glyph height in font pixels.
pub const GLYPH_H: u32 = 7;
/// Horizontal advance from one glyph to the next, in font pixels.
pub const ADVANCE: u32 = 6;

/// The seven 5-bit rows of `c`, or `None` for a character the font lacks.
pub fn glyph(c: char) -> Option<[u8; 7]> {
    Some(match c {
        '0' => [0x0e, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0e],
        '1' => [0x04, 0x0c, 0x04, 0x04, 0x04, 0x04, 0x0e],
        '2' => [0x0e, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1f],
        '3' => [0x1f, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0e],
        '4' => [0x02, 0x06, 0x0a, 0x12, 0x1f, 0x02, 0x02],
        '5' => [0x1f, 0x10, 0x1e, 0x01, 0x01, 0x11, 0x0e],
        '6' => [0x06, 0x08, 0x10, 0x1e, 0x11, 0x11, 0x0e],
        '7' => [0x1f, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0e, 0x11, 0x11, 0x0e, 0x11, 0x11, 0x0e],
        '9' => [0x0e, 0x11, 0x11, 0x0f, 0x01, 0x02, 0x0c],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0c, 0x0c],
        '-' => [0x00, 0x00, 0x00, 0x1f, 0x00, 0x00, 0x00],
        '+' => [0x00, 0x04, 0x04, 0x1f, 0x04, 0x04, 0x00],
        '=' => [0x00, 0x00, 0x1f, 0x00, 0x1f, 0x00, 0x00],
        't' => [0x08, 0x08, 0x1c, 0x08, 0x08, 0x09, 0x06],
        's' => [0x00, 0x00, 0x0e, 0x10, 0x0e, 0x01, 0x1e],
        'e' => [0x00, 0x00, 0x0e, 0x11, 0x1f, 0x10, 0x0e],
        ' ' => [0; 7],
        _ => return None,
    })
}

/// The lit pixels of `text` as horizontal runs `(column, row, length)` in font pixels,
/// row 0 at the top; glyph `n` starts at column `n * ADVANCE`.
pub fn runs(text: &str) -> Vec<(u32, u32, u32)> {
    let mut out = Vec::new();
    for (n, c) in text.chars().enumerate() {
        let Some(rows) = glyph(c) else { continue };
        let x0 = n as u32 * ADVANCE;
        for (row, bits) in rows.iter().enumerate() {
            let mut col = 0;
            while col < GLYPH_W {
                if bits & (0x10 >> col) != 0 {
                    let start = col;
                    while col < GLYPH_W && bits & (0x10 >> col) != 0 {
                        col += 1;
                    }
                    out.push((x0 + start, row as u32, col - start));
                } else {
                    col += 1;
                }
            }
        }
    }
    out
}

/// Width of `text` in font pixels (no trailing gap).
pub fn text_width(text: &str) -> u32 {
    let n = text.chars().count() as u32;
    if n == 0 {
        0
    } else {
        n * ADVANCE - (ADVANCE - GLYPH_W)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_characters_exist_and_fit_five_bits() {
        for c in "t = -0123456789.+e s".chars() {
            let g = glyph(c).unwrap_or_else(|| panic!("no glyph for {c:?}"));
            assert!(g.iter().all(|r| *r < 32), "{c:?} is wider than 5 bits");
        }
        assert!(glyph('Q').is_none());
    }

    #[test]
    fn runs_cover_exactly_the_lit_bits() {
        let lit: u32 = runs("1").iter().map(|r| r.2).sum();
        let bits: u32 = glyph('1').unwrap().iter().map(|r| r.count_ones()).sum();
        assert_eq!(lit, bits);
        // The second glyph starts one advance to the right.
        assert!(runs(" 1").iter().all(|r| r.0 >= ADVANCE));
        assert_eq!(text_width("12"), 11);
    }
}
