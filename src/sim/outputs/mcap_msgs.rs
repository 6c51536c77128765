//! The ROS 2 message types `run.mcap` carries: their `ros2msg` schema texts and their CDR
//! encoders ([`super::cdr`]).
//!
//! Types: `geometry_msgs/msg/PoseArray`, `nav_msgs/msg/OccupancyGrid`, `std_msgs/msg/String`
//! and the types they are made of (`std_msgs/Header`, `builtin_interfaces/Time`,
//! `geometry_msgs/Pose`, `Point`, `Quaternion`, `nav_msgs/MapMetaData`).
//!
//! Invariant: a schema text is the complete definition ROS 2 tools expect (rosbag2's
//! `ros2msg` encoding): the top-level definition first, then every type it depends on,
//! recursively and once each, each after a line of 80 `=` and a line `MSG: pkg/Type`. The
//! encoders write exactly the fields of these definitions, in order.

use super::cdr::CdrWriter;

/// The `frame_id` of every stamped message: the world rectangle's own coordinates (m).
pub const WORLD_FRAME: &str = "world";

/// One `.msg` definition and the types its fields name.
struct MsgDef {
    /// `pkg/Type`.
    name: &'static str,
    /// The fields, one per line.
    text: &'static str,
    deps: &'static [&'static MsgDef],
}

const TIME: MsgDef = MsgDef {
    name: "builtin_interfaces/Time",
    text: "int32 sec\nuint32 nanosec\n",
    deps: &[],
};
const HEADER: MsgDef = MsgDef {
    name: "std_msgs/Header",
    text: "builtin_interfaces/Time stamp\nstring frame_id\n",
    deps: &[&TIME],
};
const POINT: MsgDef = MsgDef {
    name: "geometry_msgs/Point",
    text: "float64 x\nfloat64 y\nfloat64 z\n",
    deps: &[],
};
const QUATERNION: MsgDef = MsgDef {
    name: "geometry_msgs/Quaternion",
    text: "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    deps: &[],
};
const POSE: MsgDef = MsgDef {
    name: "geometry_msgs/Pose",
    text: "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    deps: &[&POINT, &QUATERNION],
};
const POSE_ARRAY: MsgDef = MsgDef {
    name: "geometry_msgs/PoseArray",
    text: "std_msgs/Header header\ngeometry_msgs/Pose[] poses\n",
    deps: &[&HEADER, &POSE],
};
const MAP_META_DATA: MsgDef = MsgDef {
    name: "nav_msgs/MapMetaData",
    text: "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\n\
           uint32 height\ngeometry_msgs/Pose origin\n",
    deps: &[&TIME, &POSE],
};
const OCCUPANCY_GRID: MsgDef = MsgDef {
    name: "nav_msgs/OccupancyGrid",
    text: "std_msgs/Header header\nnav_msgs/MapMetaData info\nint8[] data\n",
    deps: &[&HEADER, &MAP_META_DATA],
};
const STRING: MsgDef = MsgDef {
    name: "std_msgs/String",
    text: "string data\n",
    deps: &[],
};

/// A top-level message type of the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RosType {
    /// `geometry_msgs/msg/PoseArray`.
    PoseArray,
    /// `nav_msgs/msg/OccupancyGrid`.
    OccupancyGrid,
    /// `std_msgs/msg/String`.
    String,
}

impl RosType {
    fn def(self) -> &'static MsgDef {
        match self {
            RosType::PoseArray => &POSE_ARRAY,
            RosType::OccupancyGrid => &OCCUPANCY_GRID,
            RosType::String => &STRING,
        }
    }

    /// The schema name, `pkg/msg/Type`.
    pub fn schema_name(self) -> String {
        let (pkg, ty) = self.def().name.split_once('/').expect("pkg/Type");
        format!("{pkg}/msg/{ty}")
    }

    /// The complete `ros2msg` definition (see the module docs).
    pub fn schema_text(self) -> String {
        let top = self.def();
        let mut order: Vec<&MsgDef> = Vec::new();
        collect_deps(top, &mut order);
        let mut text = top.text.to_string();
        for d in order {
            text.push_str(&"=".repeat(80));
            text.push_str("\nMSG: ");
            text.push_str(d.name);
            text.push('\n');
            text.push_str(d.text);
        }
        text
    }
}

/// The dependencies of `def`, depth first, each once.
fn collect_deps(def: &MsgDef, order: &mut Vec<&'static MsgDef>) {
    for &d in def.deps {
        if !order.iter().any(|o| o.name == d.name) {
            order.push(d);
            collect_deps(d, order);
        }
    }
}

/// Simulation time `t` (s, >= 0) in whole nanoseconds: the MCAP log and publish time.
pub fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// A planar pose: `(x, y)` (m) and the heading `yaw` (rad) about +z.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanarPose {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Heading (rad); 0 for an identity orientation.
    pub yaw: f64,
}

fn header(w: &mut CdrWriter, stamp_ns: u64) {
    time(w, stamp_ns);
    w.string(WORLD_FRAME);
}

fn time(w: &mut CdrWriter, ns: u64) {
    w.i32((ns / 1_000_000_000) as i32)
        .u32((ns % 1_000_000_000) as u32);
}

fn pose(w: &mut CdrWriter, p: PlanarPose) {
    let (s, c) = (0.5 * p.yaw).sin_cos();
    w.f64(p.x).f64(p.y).f64(0.0);
    w.f64(0.0).f64(0.0).f64(s).f64(c);
}

/// A `PoseArray` stamped `stamp_ns` in [`WORLD_FRAME`]: z = 0, each yaw as a quaternion
/// about z.
pub fn pose_array(stamp_ns: u64, poses: impl ExactSizeIterator<Item = PlanarPose>) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(32 + 56 * poses.len());
    header(&mut w, stamp_ns);
    w.sequence_len(poses.len());
    for p in poses {
        pose(&mut w, p);
    }
    w.finish()
}

/// The placement of a grid message: `width x height` cells of side `resolution` (m), cell
/// (0, 0) with its lower-left corner at `origin` (m), rows from `origin.y` upwards.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridPlacement {
    /// Cell side (m).
    pub resolution: f32,
    /// Cells per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Lower-left corner of cell (0, 0) (m).
    pub origin: [f64; 2],
}

/// An `OccupancyGrid` stamped `stamp_ns` in [`WORLD_FRAME`] with `data` (row-major,
/// `width * height` values, 0..=100 or -1).
pub fn occupancy_grid(stamp_ns: u64, at: &GridPlacement, data: &[i8]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(96 + data.len());
    header(&mut w, stamp_ns);
    time(&mut w, stamp_ns);
    w.f32(at.resolution).u32(at.width).u32(at.height);
    pose(
        &mut w,
        PlanarPose {
            x: at.origin[0],
            y: at.origin[1],
            yaw: 0.0,
        },
    );
    w.byte_sequence(bytemuck::cast_slice(data));
    w.finish()
}

/// A `std_msgs/String`.
pub fn string(data: &str) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(8 + data.len());
    w.string(data);
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schema_texts_hold_every_dependency_once_after_the_delimiter() {
        let rule = "=".repeat(80);
        let text = RosType::PoseArray.schema_text();
        let expected = format!(
            "std_msgs/Header header\ngeometry_msgs/Pose[] poses\n\
             {rule}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
             {rule}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n\
             {rule}\nMSG: geometry_msgs/Pose\ngeometry_msgs/Point position\n\
             geometry_msgs/Quaternion orientation\n\
             {rule}\nMSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n\
             {rule}\nMSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
        );
        assert_eq!(text, expected);
        assert_eq!(
            RosType::PoseArray.schema_name(),
            "geometry_msgs/msg/PoseArray"
        );

        // Time and Pose are reached twice (header and map metadata) but listed once.
        let grid = RosType::OccupancyGrid.schema_text();
        for name in [
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "nav_msgs/MapMetaData",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion",
        ] {
            let line = format!("{rule}\nMSG: {name}\n");
            assert_eq!(grid.matches(&line).count(), 1, "{name} in\n{grid}");
        }
        assert!(grid.starts_with("std_msgs/Header header\n"));
        assert_eq!(RosType::String.schema_text(), "string data\n");
    }

    #[test]
    fn pose_array_layout() {
        let bytes = pose_array(
            1_500_000_000,
            [PlanarPose {
                x: 2.0,
                y: -1.0,
                yaw: std::f64::consts::PI,
            }]
            .into_iter(),
        );
        let mut expected = vec![0, 1, 0, 0];
        expected.extend(1i32.to_le_bytes()); // sec
        expected.extend(500_000_000u32.to_le_bytes()); // nanosec
        expected.extend(6u32.to_le_bytes()); // "world" + NUL
        expected.extend(b"world\0");
        expected.extend([0, 0]); // 18 -> 20
        expected.extend(1u32.to_le_bytes()); // one pose, ends at 24: no padding
        let (s, c) = (0.5 * std::f64::consts::PI).sin_cos();
        for v in [2.0, -1.0, 0.0, 0.0, 0.0, s, c] {
            expected.extend(f64::to_le_bytes(v));
        }
        assert_eq!(bytes, expected);
    }

    #[test]
    fn occupancy_grid_layout() {
        let at = GridPlacement {
            resolution: 0.5,
            width: 3,
            height: 1,
            origin: [-1.0, 2.0],
        };
        let bytes = occupancy_grid(2_000_000_001, &at, &[0, 100, -1]);
        let mut expected = vec![0, 1, 0, 0];
        expected.extend(2i32.to_le_bytes());
        expected.extend(1u32.to_le_bytes());
        expected.extend(6u32.to_le_bytes());
        expected.extend(b"world\0");
        expected.extend([0, 0]); // 18 -> 20
        expected.extend(2i32.to_le_bytes()); // map_load_time = stamp
        expected.extend(1u32.to_le_bytes());
        expected.extend(0.5f32.to_le_bytes()); // resolution at 28
        expected.extend(3u32.to_le_bytes());
        expected.extend(1u32.to_le_bytes()); // ends at 40: f64s aligned
        for v in [-1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 1.0] {
            expected.extend(f64::to_le_bytes(v));
        }
        expected.extend(3u32.to_le_bytes());
        expected.extend([0u8, 100, 255]);
        assert_eq!(bytes, expected);
    }

    #[test]
    fn times_in_nanoseconds() {
        assert_eq!(nanos(0.0), 0);
        assert_eq!(nanos(0.01), 10_000_000);
        assert_eq!(nanos(120.0), 120_000_000_000);
        assert_eq!(nanos(-0.0), 0);
        assert_eq!(string("{}"), [0, 1, 0, 0, 3, 0, 0, 0, b'{', b'}', 0]);
    }
}
