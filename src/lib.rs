//! # swarmcover
//!
//! Multi-agent coverage control on dense grids, after Turanli & Temeltas, "Multi-Agent
//! Coverage Control with Bounded Gain Forgetting Composite Adaptive Controller".
//!
//! A density Psi over a 2-D world is sampled on a grid; every agent owns its Voronoi cell;
//! the cell's mass, centroid and cost drive the agents. One [`Engine::integrate`] call runs
//! the data flow, one module per stage:
//!
//! ```text
//!  density ──> labels ──> integrals ──> neighbours ──> agents + controllers ──> render / plots
//!  Psi(q,t)    owner of    mass, centroid,  pairs whose     unicycles (RK4),      PNG frames,
//!  per cell    every cell  cost per agent   cells touch     baseline/FL/BGF/Lloyd metric plots
//! ```
//!
//! 1. [`density`]: the density Psi at every cell centre;
//! 2. [`labels`]: the Voronoi owner of every cell (exact, or jump flooding on the GPU);
//! 3. [`integrals`]: each agent's cell mass, centroid and cost (eqs. 3-5);
//! 4. [`neighbours`]: the pairs of agents whose cells touch.
//!
//! On top of it the closed loop: [`agents`] (unicycles, RK4), [`control`] (baseline, FL,
//! BGF, Lloyd), [`scenario`] (TOML files and presets) and [`sim`] (the runner, metrics,
//! summary, and [`sim::outputs`]: a run written to a directory, which every front end calls).
//!
//! [`Engine`] runs the four stages on a GPU through wgpu ([`gpu`]) or on the CPU, whose f64
//! implementation is the reference the GPU is tested against.
//!
//! Conventions: lengths in metres, times in seconds, positions as [`glam::DVec2`] (re-exported
//! as [`swarmcover::glam`](glam) so callers need not pin the same glam version).
//!
//! ```
//! use swarmcover::glam::DVec2;
//! use swarmcover::{Backend, Density, Engine, EngineConfig, Grid, World};
//!
//! let world = World::new(0.0, 0.0, 10.0, 10.0)?;
//! let mut engine = Engine::new(EngineConfig::new(world, Grid::new(128, 128)?).backend(Backend::Cpu))?;
//! let density = Density::parse("ring:cx=5,cy=5,r=3.5,sigma2=0.05,peak=1,floor=0.001", &world)?;
//! let stats = engine.integrate(&density, 0.0, &[DVec2::new(2.0, 2.0), DVec2::new(7.0, 6.0)])?;
//! assert_eq!(stats.agents.len(), 2);
//! println!("centroid of agent 0: {}", stats.agents[0].centroid);
//! # Ok::<(), swarmcover::Error>(())
//! ```
//!
//! ## Features
//!
//! | feature | default | what it adds |
//! |---|---|---|
//! | `cli` | yes | the `swarmcover` binary and `cli` (clap, indicatif, signal-hook); implies `render` and `plots` |
//! | `render` | yes | off-screen frames: `render` (CPU and wgpu renderers, PNG writer) |
//! | `plots` | yes | metric plots: `plots` (plotters with an embedded font) |
//!
//! `swarmcover = { version = "0.1", default-features = false }` is the engine, the agents,
//! the controllers, the scenarios and the simulation loop without any of them.
#![cfg_attr(docsrs, feature(doc_cfg))]

pub mod agents;
pub mod atomic_file;
#[cfg(feature = "cli")]
pub mod cli;
pub mod control;
pub mod density;
pub mod engine;
pub mod error;
pub mod gpu;
mod huge_pages;
pub mod integrals;
pub mod labels;
pub mod memory;
pub mod neighbours;
pub mod obstacles;
mod parallel;
#[cfg(feature = "plots")]
pub mod plots;
mod pow2;
#[cfg(feature = "render")]
pub mod render;
pub mod scenario;
pub mod sim;
mod simd;
pub mod world;

pub use agents::{Agent, Command, Pose};
pub use control::{Controller, ControllerKind};
pub use density::{Density, Gaussian, ImageField, Radius, Ring, Shape, Term, Window};
pub use engine::{Backend, BatchEngine, Engine, EngineConfig, TransferCounts, WorldStep};
pub use error::{Error, Result};
pub use integrals::{AgentCell, CellStats};
pub use labels::{JfaVariant, LabelMethod};
pub use scenario::Scenario;
pub use sim::{Observer, Simulation, StepView};
pub use world::{Frame, Grid, World};

/// The vector types the API takes and returns (`DVec2` positions in metres), re-exported so a
/// dependent crate uses the same glam version as swarmcover.
pub use glam;

/// The README's Rust examples, compiled and run as doctests so they cannot rot.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
