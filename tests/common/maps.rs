//! Obstacle maps of the 10 x 10 m world shared by the geodesic tests (CPU and GPU): a wall
//! with a gap above it, rooms joined by doors, a maze of rectangles, a disc and a diagonal
//! polygon (obstacle SPECs as `--obstacles` takes them).

/// A wall from the floor to y = 7.5 m.
pub const WALL: &str = "rect:x0=4.6,y0=0,x1=5.4,y1=7.5";
/// Four rooms: walls along y = 5 and x = 5 with doors.
pub const ROOMS: &str = "rect:x0=0,y0=4.8,x1=4,y1=5.2 + rect:x0=5,y0=4.8,x1=10,y1=5.2 \
    + rect:x0=4.8,y0=0,x1=5.2,y1=2 + rect:x0=4.8,y0=3,x1=5.2,y1=7 + rect:x0=4.8,y0=8,x1=5.2,y1=10";
/// A maze of six rectangles.
pub const MAZE: &str = "rect:x0=1,y0=1,x1=9,y1=1.6 + rect:x0=1,y0=1,x1=1.6,y1=8 \
    + rect:x0=3,y0=3,x1=10,y1=3.6 + rect:x0=3,y0=5.4,x1=8,y1=6 + rect:x0=7.4,y0=5.4,x1=8,y1=9 \
    + rect:x0=2.5,y0=8,x1=6,y1=8.6";
/// A disc in the middle.
pub const DISC: &str = "disc:cx=5,cy=5,r=2.3";
/// A thin quadrilateral along the diagonal.
pub const DIAGONAL: &str = "polygon:x=1;8.5;9;1.5,y=1.5;9;8.5;1";

/// The maps every geodesic test runs on: name, SPEC and grid (width, height); the last has
/// rectangular cells.
pub const MAPS: &[(&str, &str, u32, u32)] = &[
    ("wall", WALL, 40, 40),
    ("rooms", ROOMS, 40, 40),
    ("maze", MAZE, 40, 40),
    ("disc", DISC, 36, 36),
    ("diagonal wall", DIAGONAL, 40, 40),
    ("rooms, rectangular cells", ROOMS, 48, 30),
];
