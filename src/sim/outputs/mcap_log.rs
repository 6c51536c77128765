//! `run.mcap`: the run as ROS 2 messages, for `ros2 bag` (with the MCAP storage plugin) and
//! Foxglove.
//!
//! Input: every step's [`StepView`]; the metrics interval (`output.record_every`) and the
//! frame interval (the run's `--frames-every`, else 25 per simulated second, also when no
//! frames are drawn). Output: one MCAP file (profile `ros2`, `ros2msg` schemas, CDR
//! messages, LZ4 chunks) with these channels, every message stamped in frame `world` with
//! log time = publish time = header stamp = simulation time (ns from t = 0):
//! - `/swarm/poses` (`geometry_msgs/msg/PoseArray`, every metrics row): each agent's pose in
//!   agent order, z = 0, the heading as a quaternion about z;
//! - `/swarm/targets` (`geometry_msgs/msg/PoseArray`, every metrics row): each agent's
//!   Voronoi centroid, identity orientation;
//! - `/swarm/metrics` (`std_msgs/msg/String`, every metrics row): JSON
//!   `{"t", "J", "mass_total", "consensus_error", "e": [..], "psi": [..], "aerr": [..]}`,
//!   the same figures as the `metrics.csv` row (per agent: distance to target (m), heading
//!   error (rad), `|a_hat - a|`);
//! - `/swarm/density` (`nav_msgs/msg/OccupancyGrid`, every frame): the density on the grid,
//!   `round(100 psi / max psi)` of that step (0 where the density is 0 everywhere);
//! - `/swarm/cells` (`nav_msgs/msg/OccupancyGrid`, every frame): the Voronoi owner `k` of
//!   each grid cell as `floor(100 k / (n - 1))` (distinct owners get distinct values up to
//!   101 agents).
//!
//! Both grids are placed in the world: resolution = cell width, origin = the world's lower
//! left corner, rows from `y0` upwards (the grid's own order), so they lie under the poses
//! in a 3D view. Invariant: the file is written through an [`AtomicFile`]; it appears,
//! whole, only at [`McapRecorder::close`] (also after a stop or an error, holding the steps
//! that ran), or not at all.

use super::mcap_msgs::{self, nanos, GridPlacement, PlanarPose, RosType};
use crate::atomic_file::AtomicFile;
use crate::density::Density;
use crate::error::{Error, Result};
use crate::sim::{Observer, StepView};
use crate::world::Frame;
use std::collections::BTreeMap;
use std::path::Path;

/// The file name in a run directory.
pub const MCAP_FILE: &str = "run.mcap";

/// The channels, in the order they are added.
pub const TOPICS: [(&str, RosType); 5] = [
    ("/swarm/poses", RosType::PoseArray),
    ("/swarm/targets", RosType::PoseArray),
    ("/swarm/metrics", RosType::String),
    ("/swarm/density", RosType::OccupancyGrid),
    ("/swarm/cells", RosType::OccupancyGrid),
];

/// How often each kind of message is written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct McapRates {
    /// Poses, targets and metrics every this many steps (>= 1).
    pub metrics_every: u64,
    /// Density and cells every this many steps (>= 1).
    pub frames_every: u64,
}

/// An [`Observer`] writing `run.mcap`; see the module docs.
pub struct McapRecorder {
    writer: Option<::mcap::Writer<AtomicFile>>,
    name: String,
    channels: [u16; TOPICS.len()],
    sequence: u32,
    rates: McapRates,
    density: Density,
    placement: GridPlacement,
    frame: Frame,
    next_step: u64,
    grid: Vec<i8>,
}

impl McapRecorder {
    /// Starts `path` (its folder must exist) for a run over `frame` with `density`.
    pub fn create(path: &Path, frame: Frame, density: Density, rates: McapRates) -> Result<Self> {
        let name = path.display().to_string();
        let fail = |e: ::mcap::McapError| mcap_error(&name, e);
        let file = AtomicFile::create(path)?;
        let options = ::mcap::WriteOptions::new()
            .profile("ros2")
            .compression(Some(::mcap::Compression::Lz4));
        let mut writer = options.create(file).map_err(fail)?;
        let qos = BTreeMap::from([("offered_qos_profiles".to_string(), String::new())]);
        let mut channels = [0u16; TOPICS.len()];
        for (slot, (topic, ty)) in channels.iter_mut().zip(TOPICS) {
            let text = ty.schema_text();
            let schema = writer
                .add_schema(&ty.schema_name(), "ros2msg", text.as_bytes())
                .map_err(fail)?;
            *slot = writer
                .add_channel(schema, topic, "cdr", &qos)
                .map_err(fail)?;
        }
        let cell = frame.cell_size();
        Ok(McapRecorder {
            writer: Some(writer),
            name,
            channels,
            sequence: 0,
            rates: McapRates {
                metrics_every: rates.metrics_every.max(1),
                frames_every: rates.frames_every.max(1),
            },
            density,
            placement: GridPlacement {
                resolution: cell.x as f32,
                width: frame.grid.width,
                height: frame.grid.height,
                origin: [frame.world.x0, frame.world.y0],
            },
            frame,
            next_step: 0,
            grid: Vec::new(),
        })
    }

    /// Ends the file (summary and footer) and gives it its final name. Safe to call more
    /// than once; after the first call the recorder writes nothing.
    pub fn close(&mut self) -> Result<()> {
        let Some(mut writer) = self.writer.take() else {
            return Ok(());
        };
        writer.finish().map_err(|e| mcap_error(&self.name, e))?;
        writer.into_inner().commit()
    }

    fn write(&mut self, channel: usize, t: f64, data: &[u8]) -> Result<()> {
        let Some(writer) = self.writer.as_mut() else {
            return Ok(());
        };
        let time = nanos(t);
        let header = ::mcap::records::MessageHeader {
            channel_id: self.channels[channel],
            sequence: self.sequence,
            log_time: time,
            publish_time: time,
        };
        self.sequence = self.sequence.wrapping_add(1);
        writer
            .write_to_known_channel(&header, data)
            .map_err(|e| mcap_error(&self.name, e))
    }

    fn write_metrics(&mut self, v: &StepView<'_>) -> Result<()> {
        let ns = nanos(v.t);
        let poses = v.poses.iter().map(|p| PlanarPose {
            x: p.x,
            y: p.y,
            yaw: p.phi,
        });
        self.write(0, v.t, &mcap_msgs::pose_array(ns, poses))?;
        let targets = v.targets.iter().map(|c| PlanarPose {
            x: c.x,
            y: c.y,
            yaw: 0.0,
        });
        self.write(1, v.t, &mcap_msgs::pose_array(ns, targets))?;
        let json = serde_json::json!({
            "t": v.t,
            "J": v.stats.total_cost,
            "mass_total": v.stats.total_mass,
            "consensus_error": v.consensus_error,
            "e": v.errors.iter().map(|p| p.e).collect::<Vec<_>>(),
            "psi": v.errors.iter().map(|p| p.psi).collect::<Vec<_>>(),
            "aerr": v.estimates.iter().zip(v.truth).map(|(a, b)| (*a - *b).length()).collect::<Vec<_>>(),
        });
        self.write(2, v.t, &mcap_msgs::string(&json.to_string()))
    }

    fn write_grids(&mut self, v: &StepView<'_>) -> Result<()> {
        let labels = v.stats.labels.as_deref().ok_or_else(|| Error::Mcap {
            path: self.name.clone(),
            reason: format!(
                "step {} is due a cells grid but the engine read no labels back",
                v.step
            ),
        })?;
        let ns = nanos(v.t);
        let sampled;
        let psi = match v
            .engine
            .step_psi()
            .filter(|_| *v.engine.frame() == self.frame)
        {
            Some(psi) => psi,
            None => {
                sampled = self.density.at(v.t).sample_grid(&self.frame);
                &sampled
            }
        };
        density_levels(psi, &mut self.grid);
        let msg = mcap_msgs::occupancy_grid(ns, &self.placement, &self.grid);
        self.write(3, v.t, &msg)?;
        cell_levels(labels, v.poses.len(), &mut self.grid);
        let msg = mcap_msgs::occupancy_grid(ns, &self.placement, &self.grid);
        self.write(4, v.t, &msg)
    }
}

impl Observer for McapRecorder {
    fn wants_labels(&self) -> bool {
        self.writer.is_some() && self.next_step.is_multiple_of(self.rates.frames_every)
    }

    fn observe(&mut self, v: &StepView<'_>) -> Result<()> {
        self.next_step = v.step + 1;
        if self.writer.is_none() {
            return Ok(());
        }
        if v.step.is_multiple_of(self.rates.metrics_every) {
            self.write_metrics(v)?;
        }
        if v.step.is_multiple_of(self.rates.frames_every) {
            self.write_grids(v)?;
        }
        Ok(())
    }
}

fn mcap_error(name: &str, e: ::mcap::McapError) -> Error {
    Error::Mcap {
        path: name.to_string(),
        reason: e.to_string(),
    }
}

/// `round(100 psi / max psi)` per cell into `out` (all 0 when the maximum is not positive).
fn density_levels(psi: &[f64], out: &mut Vec<i8>) {
    let max = psi.iter().copied().fold(0.0f64, f64::max);
    out.clear();
    out.extend(psi.iter().map(|&p| {
        if max > 0.0 && p > 0.0 {
            (100.0 * p / max).round().min(100.0) as i8
        } else {
            0
        }
    }));
}

/// `floor(100 k / (n - 1))` per cell of owner `k` among `n` agents into `out`.
fn cell_levels(labels: &[u32], n: usize, out: &mut Vec<i8>) {
    let span = (n.max(2) - 1) as u64;
    out.clear();
    out.extend(
        labels
            .iter()
            .map(|&k| (100 * (k as u64).min(span) / span) as i8),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn density_levels_scale_to_the_step_maximum() {
        let mut out = Vec::new();
        density_levels(&[0.0, 0.5, 1.0, 2.0, 0.011], &mut out);
        assert_eq!(out, [0, 25, 50, 100, 1]);
        density_levels(&[0.0, 0.0], &mut out);
        assert_eq!(out, [0, 0]);
    }

    #[test]
    fn cell_levels_spread_the_owners_over_0_to_100() {
        let mut out = Vec::new();
        cell_levels(&[0, 1, 2, 3, 4], 5, &mut out);
        assert_eq!(out, [0, 25, 50, 75, 100]);
        cell_levels(&[0, 0], 1, &mut out);
        assert_eq!(out, [0, 0]);
        // 101 agents: every owner its own value.
        let labels: Vec<u32> = (0..101).collect();
        cell_levels(&labels, 101, &mut out);
        assert_eq!(out, (0..=100).collect::<Vec<i8>>());
    }
}
