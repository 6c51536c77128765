// Psi at a cell centre from resolved density terms (see src/density/gpu.rs), shared by the
// density pass (density.wgsl) and the exact labelling's first pass when it evaluates the
// density itself (certify_fused.wgsl): one copy of the arithmetic, so both give the same bits.
// Term kinds: 0 uniform (p0.x = value); 1 ring (p0 = centre.xy, radius, sigma2; p1 = peak,
// floor); 2 Gaussian (p0 = mean.xy, inverse covariance a, b; p1 = c, peak); 3 image
// (p0 = left, top, width, height in metres; p1.x = scale; img_* = offset and pixel size).
// Positions are relative to the world's lower-left corner, for f32 precision.
// Needs common.wgsl (Params) and, declared by the including stage, `terms: array<Term>` and
// `images: array<f32>` (the concatenated luminance planes).

struct Term {
    kind: u32,
    img_offset: u32,
    img_w: u32,
    img_h: u32,
    p0: vec4<f32>,
    p1: vec4<f32>,
}

fn pixel(t: Term, u: u32, v: u32) -> f32 {
    return images[t.img_offset + v * t.img_w + u];
}

fn image_value(t: Term, q: vec2<f32>) -> f32 {
    let wf = f32(t.img_w);
    let hf = f32(t.img_h);
    let u = clamp((q.x - t.p0.x) / t.p0.z * wf - 0.5, 0.0, wf - 1.0);
    let v = clamp((t.p0.y - q.y) / t.p0.w * hf - 0.5, 0.0, hf - 1.0);
    let u0 = floor(u);
    let v0 = floor(v);
    let fu = u - u0;
    let fv = v - v0;
    let iu0 = u32(u0);
    let iv0 = u32(v0);
    let iu1 = min(iu0 + 1u, t.img_w - 1u);
    let iv1 = min(iv0 + 1u, t.img_h - 1u);
    let top = pixel(t, iu0, iv0) * (1.0 - fu) + pixel(t, iu1, iv0) * fu;
    let bottom = pixel(t, iu0, iv1) * (1.0 - fu) + pixel(t, iu1, iv1) * fu;
    return t.p1.x * (top * (1.0 - fv) + bottom * fv);
}

fn term_value(t: Term, q: vec2<f32>) -> f32 {
    switch t.kind {
        case 0u: {
            return t.p0.x;
        }
        case 1u: {
            let d = length(q - t.p0.xy) - t.p0.z;
            return t.p1.y + t.p1.x * exp(-d * d / (2.0 * t.p0.w));
        }
        case 2u: {
            let d = q - t.p0.xy;
            let quad = t.p0.z * d.x * d.x + 2.0 * t.p0.w * d.x * d.y + t.p1.x * d.y * d.y;
            return t.p1.y * exp(-0.5 * quad);
        }
        default: {
            return image_value(t, q);
        }
    }
}

// Psi (prescaled) at the centre of cell (i, j).
fn density_at_cell(i: u32, j: u32) -> f32 {
    let q = vec2<f32>((f32(i) + 0.5) * params.cell_w, (f32(j) + 0.5) * params.cell_h);
    var v = 0.0;
    for (var k = 0u; k < params.n_terms; k++) {
        v += term_value(terms[k], q);
    }
    return v;
}
