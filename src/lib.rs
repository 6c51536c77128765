//! # swarmcover
//!
//! Multi-agent coverage control on dense grids, after Turanli & Temeltas, "Multi-Agent
//! Coverage Control with Bounded Gain Forgetting Composite Adaptive Controller".
//!
//! The data flow, one module per stage:
//! 1. [`density`]: the density Psi at every cell centre;
//! 2. [`labels`]: the Voronoi owner of every cell (exact or jump flooding);
//! 3. [`integrals`]: each agent's cell mass, centroid and cost (eqs. 3-5);
//! 4. [`neighbours`]: the pairs of agents whose cells touch.
//!
//! On top of it the closed loop: [`agents`] (unicycles, RK4), [`control`] (baseline, FL,
//! BGF, Lloyd), [`scenario`] (TOML files and presets) and [`sim`] (the runner, metrics and
//! summary).
//!
//! [`Engine`] runs the four stages on a GPU through wgpu ([`gpu`]) or on the CPU, whose f64
//! implementation is the reference the GPU is tested against.
//!
//! ```no_run
//! use swarmcover::{Backend, Density, Engine, EngineConfig, Grid, World};
//! use glam::DVec2;
//! let world = World::new(0.0, 0.0, 10.0, 10.0)?;
//! let mut engine = Engine::new(EngineConfig::new(world, Grid::new(256, 256)?).backend(Backend::Auto))?;
//! let density = Density::parse("ring:cx=5,cy=5,r=3.5,sigma2=0.05,peak=1,floor=0.001", &world)?;
//! let stats = engine.integrate(&density, 0.0, &[DVec2::new(2.0, 2.0), DVec2::new(7.0, 6.0)])?;
//! println!("centroid of agent 0: {}", stats.agents[0].centroid);
//! # Ok::<(), swarmcover::Error>(())
//! ```

pub mod agents;
pub mod cli;
pub mod control;
pub mod density;
pub mod engine;
pub mod error;
pub mod gpu;
pub mod integrals;
pub mod labels;
pub mod memory;
pub mod neighbours;
mod parallel;
mod pipeline;
pub mod plots;
pub mod render;
pub mod scenario;
pub mod sim;
mod simd;
pub mod world;

pub use agents::{Agent, Command, Pose};
pub use control::{Controller, ControllerKind};
pub use density::{Density, Gaussian, ImageField, Radius, Ring, Shape, Term, Window};
pub use engine::{Backend, Engine, EngineConfig};
pub use error::{Error, Result};
pub use integrals::{AgentCell, CellStats};
pub use labels::{JfaVariant, LabelMethod};
pub use scenario::Scenario;
pub use sim::{Observer, Simulation, StepView};
pub use world::{Frame, Grid, World};
