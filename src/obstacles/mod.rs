//! Obstacles: regions of the world that agents cannot enter and that carry no density.
//!
//! Input: an obstacle SPEC ([`Obstacles::parse`], grammar in [`spec`]) or shapes built in
//! code. Output: a [`Mask`] on the simulation's grid ([`Obstacles::rasterise`]): a cell is
//! blocked when its centre lies in an obstacle (the cell-centre convention of
//! [`crate::world`]), so a shape thinner than a cell may block no cell at all, which
//! [`Obstacles::rasterise`] refuses rather than silently ignoring.
//!
//! Invariants of a [`Mask`]: at least one cell is free; the grid's outside counts as blocked
//! (paths never leave the world). The mask also answers line-of-sight queries
//! ([`Mask::visible`]), which the geodesic labels ([`crate::labels::geodesic`]) build on.

mod mask;
mod rects;
pub mod spec;

pub use mask::{Mask, RowScratch, STEPS};

use crate::density::ImageField;
use crate::error::{Error, Result};
use crate::world::{Frame, World};
use glam::DVec2;

/// The radius (m) of an agent's body: starts keep this far from obstacles, the motion
/// safety filter ([`crate::agents::safety`]) keeps every later pose this far, and steering
/// waypoints pass obstacle corners this far out on each axis.
pub const AGENT_RADIUS: f64 = 0.1;

/// One obstacle shape, in world coordinates (m).
#[derive(Clone, Debug)]
pub enum Obstacle {
    /// The closed rectangle `[x0, x1] x [y0, y1]`.
    Rect {
        /// Left edge.
        x0: f64,
        /// Bottom edge.
        y0: f64,
        /// Right edge (> x0).
        x1: f64,
        /// Top edge (> y0).
        y1: f64,
    },
    /// The closed disc of radius `r` around `centre`.
    Disc {
        /// Centre (m).
        centre: DVec2,
        /// Radius (m), > 0.
        r: f64,
    },
    /// A simple polygon (no two edges cross, at least 3 vertices, non-zero area): its
    /// closed interior.
    Polygon(Vec<DVec2>),
    /// An image stretched over the world like a density image ([`ImageField`]): blocked
    /// where its luminance (bilinear, in [0, 1]) is below `threshold`.
    Image {
        /// The image's luminance, scale 1.
        field: ImageField,
        /// Luminance below this is blocked.
        threshold: f64,
    },
}

impl Obstacle {
    /// Whether the point `q` (m) lies in the obstacle.
    pub fn contains(&self, q: DVec2) -> bool {
        match self {
            Obstacle::Rect { x0, y0, x1, y1 } => {
                q.x >= *x0 && q.x <= *x1 && q.y >= *y0 && q.y <= *y1
            }
            Obstacle::Disc { centre, r } => (q - *centre).length_squared() <= r * r,
            Obstacle::Polygon(v) => polygon_contains(v, q),
            Obstacle::Image { field, threshold } => field.sample(q) < *threshold,
        }
    }

    /// Checks the shape is not degenerate (finite numbers, positive size, a simple
    /// polygon); `what` names it in the message.
    fn validate(&self, what: &str) -> Result<()> {
        let bad = |m: String| Err(Error::InvalidObstacles(format!("{what}: {m}")));
        match self {
            Obstacle::Rect { x0, y0, x1, y1 } => {
                if ![x0, y0, x1, y1].iter().all(|v| v.is_finite()) || x0 >= x1 || y0 >= y1 {
                    return bad(format!(
                        "need x0 < x1 and y0 < y1, got x0={x0}, y0={y0}, x1={x1}, y1={y1}"
                    ));
                }
            }
            Obstacle::Disc { centre, r } => {
                if !centre.is_finite() || !r.is_finite() || *r <= 0.0 {
                    return bad(format!(
                        "need a finite centre and a radius r > 0, got centre {centre}, r={r}"
                    ));
                }
            }
            Obstacle::Polygon(v) => {
                if v.iter().any(|p| !p.is_finite()) {
                    return bad("polygon vertices must be finite".into());
                }
                if v.len() < 3 {
                    return bad(format!(
                        "a polygon needs at least 3 vertices, got {}",
                        v.len()
                    ));
                }
                if let Some((a, b)) = crossing_edges(v) {
                    return bad(format!(
                        "edges {a} and {b} cross or touch: the polygon must be simple \
                         (list its vertices in order around it)"
                    ));
                }
                if signed_area(v) == 0.0 {
                    return bad("the polygon has zero area".into());
                }
            }
            Obstacle::Image { threshold, .. } => {
                if !(0.0..=1.0).contains(threshold) {
                    return bad(format!("threshold must be in [0, 1], got {threshold}"));
                }
            }
        }
        Ok(())
    }
}

/// A set of obstacles, each with the SPEC text it came from (for messages).
#[derive(Clone, Debug, Default)]
pub struct Obstacles {
    shapes: Vec<(Obstacle, String)>,
}

impl Obstacles {
    /// Parses an obstacle SPEC (see [`spec`]); `world` is the rectangle images are stretched
    /// over.
    pub fn parse(spec: &str, world: &World) -> Result<Obstacles> {
        spec::parse(spec, world)
    }

    /// Obstacles from shapes built in code; each is validated.
    pub fn from_shapes(shapes: Vec<Obstacle>) -> Result<Obstacles> {
        let shapes: Vec<(Obstacle, String)> = shapes
            .into_iter()
            .enumerate()
            .map(|(k, s)| (s, format!("obstacle {k}")))
            .collect();
        for (s, name) in &shapes {
            s.validate(name)?;
        }
        Ok(Obstacles { shapes })
    }

    pub(crate) fn push(&mut self, shape: Obstacle, text: String) -> Result<()> {
        shape.validate(&text)?;
        self.shapes.push((shape, text));
        Ok(())
    }

    /// The shapes, in SPEC order.
    pub fn shapes(&self) -> impl Iterator<Item = &Obstacle> {
        self.shapes.iter().map(|(s, _)| s)
    }

    /// Whether there are no obstacles at all.
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    /// Whether `q` (m) lies in any obstacle.
    pub fn contains(&self, q: DVec2) -> bool {
        self.shapes().any(|s| s.contains(q))
    }

    /// The blocked-cell mask on `frame`'s grid. Errors ([`Error::InvalidObstacles`]) when a
    /// shape blocks no cell centre (thinner than a cell, or outside the world: it would be
    /// ignored silently) or when no cell is left free.
    pub fn rasterise(&self, frame: &Frame) -> Result<Mask> {
        let (w, h) = (frame.grid.width, frame.grid.height);
        let mut blocked = vec![false; frame.grid.cells()];
        for (shape, text) in &self.shapes {
            let mut any = false;
            for j in 0..h {
                for i in 0..w {
                    if shape.contains(frame.cell_centre(i, j)) {
                        blocked[(j * w + i) as usize] = true;
                        any = true;
                    }
                }
            }
            if !any {
                return Err(Error::InvalidObstacles(format!(
                    "`{text}` covers no cell centre of the {w}x{h} grid (it is thinner than a \
                     cell or outside the world); make it larger or the grid finer"
                )));
            }
        }
        Mask::new(frame.grid, blocked)
    }
}

/// Even-odd point-in-polygon test, boundary included.
fn polygon_contains(v: &[DVec2], q: DVec2) -> bool {
    let mut inside = false;
    let n = v.len();
    for k in 0..n {
        let (a, b) = (v[k], v[(k + 1) % n]);
        if on_segment(a, b, q) {
            return true;
        }
        if (a.y > q.y) != (b.y > q.y) {
            let x = a.x + (q.y - a.y) / (b.y - a.y) * (b.x - a.x);
            if q.x < x {
                inside = !inside;
            }
        }
    }
    inside
}

fn cross(o: DVec2, a: DVec2, b: DVec2) -> f64 {
    (a - o).perp_dot(b - o)
}

fn on_segment(a: DVec2, b: DVec2, q: DVec2) -> bool {
    cross(a, b, q) == 0.0
        && q.x >= a.x.min(b.x)
        && q.x <= a.x.max(b.x)
        && q.y >= a.y.min(b.y)
        && q.y <= a.y.max(b.y)
}

/// Whether the closed segments `ab` and `cd` share a point.
fn segments_meet(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let (d1, d2) = (cross(c, d, a), cross(c, d, b));
    let (d3, d4) = (cross(a, b, c), cross(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    on_segment(c, d, a) || on_segment(c, d, b) || on_segment(a, b, c) || on_segment(a, b, d)
}

/// The first pair of polygon edges that meet other than at their shared vertex
/// (consecutive edges that fold back onto each other count), or `None` for a simple polygon.
fn crossing_edges(v: &[DVec2]) -> Option<(usize, usize)> {
    let n = v.len();
    let edge = |k: usize| (v[k], v[(k + 1) % n]);
    for a in 0..n {
        let (p, q) = edge(a);
        if p == q {
            return Some((a, a));
        }
        for b in a + 1..n {
            let (r, s) = edge(b);
            let adjacent = b == a + 1 || (a == 0 && b == n - 1);
            if adjacent {
                // They share one vertex; they must not overlap along a line.
                let (shared, other_a, other_b) = if b == a + 1 { (q, p, s) } else { (p, q, r) };
                if cross(shared, other_a, other_b) == 0.0
                    && (other_a - shared).dot(other_b - shared) > 0.0
                {
                    return Some((a, b));
                }
            } else if segments_meet(p, q, r, s) {
                return Some((a, b));
            }
        }
    }
    None
}

fn signed_area(v: &[DVec2]) -> f64 {
    let n = v.len();
    0.5 * (0..n).map(|k| v[k].perp_dot(v[(k + 1) % n])).sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_inside_and_simplicity() {
        let sq = vec![
            DVec2::new(0.0, 0.0),
            DVec2::new(2.0, 0.0),
            DVec2::new(2.0, 2.0),
            DVec2::new(0.0, 2.0),
        ];
        assert!(polygon_contains(&sq, DVec2::new(1.0, 1.0)));
        assert!(polygon_contains(&sq, DVec2::new(2.0, 1.0)));
        assert!(!polygon_contains(&sq, DVec2::new(2.1, 1.0)));
        assert_eq!(crossing_edges(&sq), None);
        let bow = vec![sq[0], sq[2], sq[1], sq[3]];
        assert!(crossing_edges(&bow).is_some());
        let fold = vec![sq[0], sq[1], DVec2::new(1.0, 0.0)];
        assert!(crossing_edges(&fold).is_some());
    }
}
