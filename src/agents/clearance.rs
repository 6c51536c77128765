//! Clearance: how far a point is from the nearest obstacle, and where that nearest point is.
//!
//! Input: the obstacle shapes ([`Obstacles`]) and the frame (for image obstacles). Output:
//! [`Clearance::nearest`], the distance (m) from a point to the union of the obstacles and
//! the obstacle point that attains it; 0 for a point inside an obstacle. The motion safety
//! filter ([`super::safety`]) and the check of starting poses build on it.
//!
//! Exact (up to rounding) for rectangles, discs and polygons. An image obstacle's edge is
//! only known through its pixels, so it counts as the union of the grid cells whose centre
//! it blocks (the cells the engine treats as blocked, each a closed square) plus every
//! point where the image itself is darker than its threshold (distance 0 there). Its
//! distance is exact for that union up to [`IMAGE_LOOKOUT`]; farther points report at least
//! that much.

use crate::obstacles::{Obstacle, Obstacles, AGENT_RADIUS};
use crate::world::Frame;
use glam::DVec2;

/// How far (m) the search for an image obstacle's blocked cells reaches around a point:
/// beyond it only "at least this far" is known, which is all the filter needs
/// (it compares with [`AGENT_RADIUS`]).
pub const IMAGE_LOOKOUT: f64 = 4.0 * AGENT_RADIUS;

/// One obstacle as the clearance sees it.
#[derive(Clone, Debug)]
enum Shape {
    Rect {
        lo: DVec2,
        hi: DVec2,
    },
    Disc {
        centre: DVec2,
        r: f64,
    },
    /// A polygon: the original (for points inside it) and its vertices.
    Polygon {
        shape: Obstacle,
        vertices: Vec<DVec2>,
    },
    /// An image: the original (for points inside it) and the cells it blocks.
    Cells {
        image: Obstacle,
        blocked: Vec<bool>,
    },
}

/// The distance from points to a set of obstacles (see the module docs).
#[derive(Clone, Debug)]
pub struct Clearance {
    frame: Frame,
    shapes: Vec<Shape>,
}

impl Clearance {
    /// The clearance of `obstacles`, whose image obstacles are rasterised on `frame`.
    pub fn new(obstacles: &Obstacles, frame: &Frame) -> Clearance {
        let shapes = obstacles
            .shapes()
            .map(|o| match o {
                Obstacle::Rect { x0, y0, x1, y1 } => Shape::Rect {
                    lo: DVec2::new(*x0, *y0),
                    hi: DVec2::new(*x1, *y1),
                },
                Obstacle::Disc { centre, r } => Shape::Disc {
                    centre: *centre,
                    r: *r,
                },
                Obstacle::Polygon(v) => Shape::Polygon {
                    shape: o.clone(),
                    vertices: v.clone(),
                },
                Obstacle::Image { .. } => {
                    let w = frame.grid.width;
                    let blocked = (0..frame.grid.cells())
                        .map(|c| o.contains(frame.cell_centre(c as u32 % w, c as u32 / w)))
                        .collect();
                    Shape::Cells {
                        image: o.clone(),
                        blocked,
                    }
                }
            })
            .collect();
        Clearance {
            frame: *frame,
            shapes,
        }
    }

    /// The distance (m) from `p` to the nearest obstacle and that obstacle point (`p`
    /// itself when it lies inside one); `(inf, p)` without obstacles.
    pub fn nearest(&self, p: DVec2) -> (f64, DVec2) {
        let mut best = (f64::INFINITY, p);
        for s in &self.shapes {
            let q = match s {
                Shape::Rect { lo, hi } => p.clamp(*lo, *hi),
                Shape::Disc { centre, r } => {
                    let d = p - *centre;
                    if d.length_squared() <= r * r {
                        p
                    } else {
                        *centre + d * (*r / d.length())
                    }
                }
                Shape::Polygon { shape, vertices } => {
                    if shape.contains(p) {
                        p
                    } else {
                        nearest_on_boundary(vertices, p)
                    }
                }
                Shape::Cells { image, blocked } => {
                    if image.contains(p) {
                        p
                    } else {
                        match self.nearest_cell(blocked, p) {
                            Some(q) => q,
                            None => continue,
                        }
                    }
                }
            };
            let d = (p - q).length();
            if d < best.0 {
                best = (d, q);
            }
        }
        if best.0.is_infinite() && self.shapes.iter().any(|s| matches!(s, Shape::Cells { .. })) {
            best.0 = IMAGE_LOOKOUT;
        }
        best
    }

    /// The distance (m) from `p` to the nearest obstacle (see [`Clearance::nearest`]).
    pub fn distance(&self, p: DVec2) -> f64 {
        self.nearest(p).0
    }

    /// The nearest point of the blocked cells within [`IMAGE_LOOKOUT`] of `p`, if any.
    fn nearest_cell(&self, blocked: &[bool], p: DVec2) -> Option<DVec2> {
        let f = &self.frame;
        let cell = f.cell_size();
        let reach = (DVec2::splat(IMAGE_LOOKOUT) / cell).ceil() + 1.0;
        let g = f.to_grid(p).round();
        let (w, h) = (f.grid.width as f64, f.grid.height as f64);
        let (i0, i1) = ((g.x - reach.x).max(0.0), (g.x + reach.x).min(w - 1.0));
        let (j0, j1) = ((g.y - reach.y).max(0.0), (g.y + reach.y).min(h - 1.0));
        if i0 > i1 || j0 > j1 {
            return None;
        }
        let mut best: Option<(f64, DVec2)> = None;
        for j in j0 as u32..=j1 as u32 {
            for i in i0 as u32..=i1 as u32 {
                if !blocked[(j * f.grid.width + i) as usize] {
                    continue;
                }
                let c = f.cell_centre(i, j);
                let q = p.clamp(c - 0.5 * cell, c + 0.5 * cell);
                let d = (p - q).length_squared();
                if best.is_none_or(|b| d < b.0) {
                    best = Some((d, q));
                }
            }
        }
        best.filter(|b| b.0.sqrt() <= IMAGE_LOOKOUT).map(|b| b.1)
    }
}

/// The point of the closed polygon boundary `v` nearest to `p`.
fn nearest_on_boundary(v: &[DVec2], p: DVec2) -> DVec2 {
    let n = v.len();
    (0..n)
        .map(|k| {
            let (a, b) = (v[k], v[(k + 1) % n]);
            let ab = b - a;
            let t = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
            a + ab * t
        })
        .min_by(|x, y| {
            (*x - p)
                .length_squared()
                .total_cmp(&(*y - p).length_squared())
        })
        .unwrap_or(p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{Grid, World};

    fn frame() -> Frame {
        Frame::new(
            World::new(0.0, 0.0, 10.0, 10.0).unwrap(),
            Grid::new(100, 100).unwrap(),
        )
        .unwrap()
    }

    #[test]
    fn distances_to_each_shape_are_exact() {
        let f = frame();
        let o = Obstacles::parse(
            "rect:x0=4,y0=0,x1=5,y1=6 + disc:cx=2,cy=8,r=1 + \
             polygon:x=7;9;9,y=7;7;9",
            &f.world,
        )
        .unwrap();
        let c = Clearance::new(&o, &f);
        // Beside the wall, beyond its top corner (diagonally), inside it.
        assert!((c.distance(DVec2::new(3.7, 3.0)) - 0.3).abs() < 1e-12);
        let (d, q) = c.nearest(DVec2::new(5.3, 6.4));
        assert!(
            (d - 0.5).abs() < 1e-12 && q == DVec2::new(5.0, 6.0),
            "{d} {q}"
        );
        assert_eq!(c.distance(DVec2::new(4.5, 1.0)), 0.0);
        // The disc, from outside and inside.
        assert!((c.distance(DVec2::new(2.0, 9.5)) - 0.5).abs() < 1e-12);
        assert_eq!(c.distance(DVec2::new(2.2, 8.1)), 0.0);
        // The triangle (7,7) (9,7) (9,9): below its bottom edge, beside its hypotenuse.
        assert!((c.distance(DVec2::new(8.0, 6.8)) - 0.2).abs() < 1e-12);
        let h = c.distance(DVec2::new(7.5, 8.5));
        assert!((h - 0.5_f64.sqrt()).abs() < 1e-12, "{h}");
        assert_eq!(c.distance(DVec2::new(8.8, 7.5)), 0.0);
    }

    #[test]
    fn no_obstacles_is_infinitely_clear() {
        let c = Clearance::new(&Obstacles::default(), &frame());
        assert_eq!(c.distance(DVec2::new(1.0, 1.0)), f64::INFINITY);
    }
}
