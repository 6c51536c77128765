//! Colours: the viridis colour map and the per-agent palette.
//!
//! Both are plain tables that the CPU and GPU renderers share (the GPU gets them uploaded
//! in one buffer), so the two cannot drift apart. Channels are sRGB-encoded values in
//! `[0, 1]`; interpolation and blending happen on those encoded values.

/// Viridis (matplotlib's perceptually uniform map, after van der Walt & Smith) sampled at 16
/// equally spaced points from 0 to 1, as 8-bit sRGB. [`viridis`] interpolates linearly.
pub const VIRIDIS_16: [[u8; 3]; 16] = [
    [0x44, 0x01, 0x54],
    [0x48, 0x1a, 0x6c],
    [0x47, 0x2f, 0x7d],
    [0x41, 0x44, 0x87],
    [0x39, 0x56, 0x8c],
    [0x31, 0x68, 0x8e],
    [0x2a, 0x78, 0x8e],
    [0x23, 0x88, 0x8e],
    [0x1f, 0x98, 0x8b],
    [0x22, 0xa8, 0x84],
    [0x35, 0xb7, 0x79],
    [0x54, 0xc5, 0x68],
    [0x7a, 0xd1, 0x51],
    [0xa5, 0xdb, 0x36],
    [0xd2, 0xe2, 0x1b],
    [0xfd, 0xe7, 0x25],
];

/// Agent colours, chosen to stand out against every viridis shade (warm hues, white, greys);
/// agent `k` uses entry `k % len`, as 8-bit sRGB.
pub const AGENT_PALETTE: [[u8; 3]; 8] = [
    [0xe4, 0x1a, 0x1c], // red
    [0xff, 0x7f, 0x00], // orange
    [0xf7, 0x81, 0xbf], // pink
    [0xff, 0xff, 0xff], // white
    [0xa6, 0x56, 0x28], // brown
    [0xc5, 0x1b, 0x7d], // magenta
    [0xfb, 0x9a, 0x99], // salmon
    [0xbd, 0xbd, 0xbd], // light grey
];

/// Flat colour of a blocked cell (an obstacle; label [`super::BLOCKED_LABEL`]): dark, so
/// walls read as walls over any density.
pub const BLOCKED: [u8; 3] = [38, 38, 44];

/// Flat colour of a free cell no agent reaches (label [`crate::labels::NO_LABEL`], e.g.
/// beyond every agent's limited range): a pale sand, unlike any viridis shade.
pub const UNREACHED: [u8; 3] = [232, 226, 208];

/// An 8-bit sRGB colour as `[0, 1]` floats.
pub fn unit(c: [u8; 3]) -> [f32; 3] {
    [
        c[0] as f32 / 255.0,
        c[1] as f32 / 255.0,
        c[2] as f32 / 255.0,
    ]
}

/// Colour of agent `k` from [`AGENT_PALETTE`], as `[0, 1]` floats.
pub fn agent_colour(k: usize) -> [f32; 3] {
    unit(AGENT_PALETTE[k % AGENT_PALETTE.len()])
}

/// Viridis at `t` (clamped to `[0, 1]`; NaN maps to 0), linearly interpolated in
/// [`VIRIDIS_16`]. This is the exact arithmetic of the renderers' colour lookup.
pub fn viridis(t: f32) -> [f32; 3] {
    lut_lookup(VIRIDIS_16.len(), |i| unit(VIRIDIS_16[i]), t)
}

/// Linear interpolation in a table of `n >= 2` colours, entry `i` being `entry(i)`; the
/// shader's `lut()` does the same operations in the same order.
pub(crate) fn lut_lookup(n: usize, entry: impl Fn(usize) -> [f32; 3], t: f32) -> [f32; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (n - 1) as f32;
    // x >= 0, so truncation is the shader's floor (without `f32::floor`'s library call).
    let i = (x as usize).min(n - 2);
    let f = x - i as f32;
    let (a, b) = (entry(i), entry(i + 1));
    [
        a[0] + (b[0] - a[0]) * f,
        a[1] + (b[1] - a[1]) * f,
        a[2] + (b[2] - a[2]) * f,
    ]
}

/// CIE L* (0 to 100) of an sRGB colour, for checking that a colour map is monotone.
pub fn lightness(c: [f32; 3]) -> f32 {
    let lin = |v: f32| {
        if v <= 0.04045 {
            v / 12.92
        } else {
            ((v + 0.055) / 1.055).powf(2.4)
        }
    };
    let y = 0.2126 * lin(c[0]) + 0.7152 * lin(c[1]) + 0.0722 * lin(c[2]);
    if y > 216.0 / 24389.0 {
        116.0 * y.cbrt() - 16.0
    } else {
        y * 24389.0 / 27.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_is_monotone_in_lightness() {
        let mut last = f32::NEG_INFINITY;
        for k in 0..=1024 {
            let l = lightness(viridis(k as f32 / 1024.0));
            assert!(
                l > last,
                "L* not increasing at t = {}: {l} <= {last}",
                k as f32 / 1024.0
            );
            last = l;
        }
    }

    #[test]
    fn viridis_hits_its_ends_and_clamps() {
        assert_eq!(viridis(0.0), unit(VIRIDIS_16[0]));
        assert_eq!(viridis(1.0), unit(VIRIDIS_16[15]));
        assert_eq!(viridis(-3.0), viridis(0.0));
        assert_eq!(viridis(7.0), viridis(1.0));
        assert_eq!(viridis(f32::NAN), viridis(0.0));
    }
}
