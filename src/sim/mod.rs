//! The runner: the closed loop of engine, controllers and agents, one step at a time.
//!
//! Each step at `t = n dt` (s):
//! 1. [`Engine::integrate`] gives every agent its Voronoi centroid (its target) and the
//!    neighbour pairs;
//! 2. each agent's controller gets an [`Observation`] (own pose, own last applied input,
//!    target, its Voronoi neighbours' current estimates) and returns a command, which the
//!    agent's limits clip and, when the world has obstacles, the motion safety filter
//!    ([`crate::agents::safety`]) trims so that no pose comes within the body radius of an
//!    obstacle;
//! 3. every [`Observer`] sees the state at `t` in a [`StepView`] (poses, targets, errors,
//!    applied commands, estimates and the [`CellStats`] with labels when an observer asks);
//! 4. every agent integrates its command over `dt` (RK4).
//!
//! [`Simulation::run`] repeats this `round(duration / dt)` times and returns the
//! [`summary::Summary`]; [`metrics::CsvRecorder`] is the observer that writes
//! `metrics.csv`. Invariant: identical scenario, seed and backend give identical runs.

pub mod metrics;
#[cfg(all(feature = "render", feature = "plots"))]
pub mod outputs;
pub mod summary;
#[cfg(all(feature = "render", feature = "plots"))]
pub mod sweep;

use crate::agents::safety::MotionGuard;
use crate::agents::{Agent, Command, Model, Pose};
use crate::control::{self, Controller, Observation, Polar};
use crate::density::Density;
use crate::engine::{Backend, Engine, EngineConfig};
use crate::error::{Error, Result};
use crate::integrals::CellStats;
use crate::scenario::Scenario;
use crate::world::Frame;
use glam::DVec2;

/// The state of the whole team at one step, as observers see it (before the agents move).
#[derive(Clone, Copy, Debug)]
pub struct StepView<'a> {
    /// Step index, from 0.
    pub step: u64,
    /// Time (s).
    pub t: f64,
    /// Step length (s).
    pub dt: f64,
    /// The world and grid.
    pub frame: &'a Frame,
    /// Poses at `t`.
    pub poses: &'a [Pose],
    /// Each agent's target (its Voronoi centroid, m).
    pub targets: &'a [DVec2],
    /// Each agent's polar errors in its driving frame (`psi = 0` for holonomic agents).
    pub errors: &'a [Polar],
    /// The commands applied over `[t, t + dt)` (after limits).
    pub commands: &'a [Command],
    /// Each agent's estimate `a_hat` at `t` (`(1, 1)` for non-adaptive laws).
    pub estimates: &'a [DVec2],
    /// Each agent's true `a = (1/b1, 1/b2)`.
    pub truth: &'a [DVec2],
    /// Sum over neighbour pairs of `|a_hat_k - a_hat_l|`.
    pub consensus_error: f64,
    /// The engine's result for this step (labels only when an observer asked).
    pub stats: &'a CellStats,
    /// The engine after this step: what it left for drawing (its device grids, its
    /// sampled Psi grid), read-only.
    pub engine: &'a Engine,
}

/// A per-step hook: metrics writers, renderers, tests.
pub trait Observer {
    /// Whether this observer needs `stats.labels` (the label grid) this step; when any
    /// observer says yes the engine reads labels back ([`Engine::set_read_labels`]).
    fn wants_labels(&self) -> bool {
        false
    }

    /// Called once per step with the state at `t`.
    fn observe(&mut self, view: &StepView<'_>) -> Result<()>;

    /// Called once after the last step.
    fn finish(&mut self) -> Result<()> {
        Ok(())
    }
}

impl<F: FnMut(&StepView<'_>) -> Result<()>> Observer for F {
    fn observe(&mut self, view: &StepView<'_>) -> Result<()> {
        self(view)
    }
}

/// A running simulation of one scenario.
pub struct Simulation {
    scenario: Scenario,
    engine: Engine,
    density: Density,
    agents: Vec<Agent>,
    controllers: Vec<Box<dyn Controller>>,
    applied: Vec<Option<Command>>,
    step: u64,
    /// The motion safety filter, when the world has obstacles and it is on.
    guard: Option<MotionGuard>,
    /// Commands the filter changed so far.
    interventions: u64,
    /// The last step's statistics, kept so the next step writes into their memory
    /// ([`Engine::integrate_into`]: no fresh per-agent vector each step).
    last: CellStats,
}

impl Simulation {
    /// Validates `scenario`, opens the engine on `backend` and builds one controller per agent
    /// from the scenario's `[controller]` table.
    pub fn new(scenario: Scenario, backend: Backend) -> Result<Simulation> {
        let controllers = (0..scenario.agents.count)
            .map(|_| control::build(&scenario.controller))
            .collect();
        Simulation::with_controllers(scenario, backend, controllers)
    }

    /// Like [`Simulation::new`] with the given controllers, one per agent (e.g. BGF agents
    /// started with different estimates).
    pub fn with_controllers(
        scenario: Scenario,
        backend: Backend,
        controllers: Vec<Box<dyn Controller>>,
    ) -> Result<Simulation> {
        scenario.validate()?;
        if controllers.len() != scenario.agents.count {
            return Err(Error::Input(format!(
                "{} controllers for {} agents",
                controllers.len(),
                scenario.agents.count
            )));
        }
        let config = EngineConfig::new(scenario.world()?, scenario.grid()?)
            .backend(backend)
            .obstacles(scenario.obstacles()?)
            .range(scenario.world.range);
        let engine = Engine::new(config)?;
        let guard = scenario
            .obstacles()?
            .map(|o| MotionGuard::new(&o, engine.frame()));
        let density = scenario.density()?;
        let agents = scenario
            .initial_poses()
            .into_iter()
            .enumerate()
            .map(|(k, pose)| {
                Agent::new(
                    pose,
                    scenario.gains_of(k),
                    scenario.agents.limits,
                    controllers[k].model(),
                )
            })
            .collect();
        Ok(Simulation {
            applied: vec![None; scenario.agents.count],
            scenario,
            engine,
            density,
            agents,
            controllers,
            step: 0,
            guard,
            interventions: 0,
            last: CellStats::default(),
        })
    }

    /// Turns the motion safety filter off (or back on, `true`): for tests and diagnostics
    /// that show what it prevents. Without obstacles there is no filter either way.
    pub fn set_motion_safety(&mut self, on: bool) -> Result<()> {
        self.guard = match (on, self.scenario.obstacles()?) {
            (true, Some(o)) => Some(MotionGuard::new(&o, self.engine.frame())),
            _ => None,
        };
        Ok(())
    }

    /// How many commands the motion safety filter has changed so far (0 without obstacles).
    pub fn safety_interventions(&self) -> u64 {
        self.interventions
    }

    /// The scenario being run.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The density the run integrates (built once, from the scenario, in
    /// [`Simulation::new`]).
    pub fn density(&self) -> &Density {
        &self.density
    }

    /// The engine (e.g. for [`Engine::backend_name`]).
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// The agents, in their current state.
    pub fn agents(&self) -> &[Agent] {
        &self.agents
    }

    /// The controllers, in their current state.
    pub fn controllers(&self) -> &[Box<dyn Controller>] {
        &self.controllers
    }

    /// Steps taken so far.
    pub fn steps_done(&self) -> u64 {
        self.step
    }

    /// Runs one step (see the module docs), showing the state to `observers`.
    pub fn step(&mut self, observers: &mut [&mut dyn Observer]) -> Result<()> {
        let dt = self.scenario.dt;
        let t = self.step as f64 * dt;
        let wants = observers.iter().any(|o| o.wants_labels());
        if wants != self.engine.config().read_labels {
            self.engine.set_read_labels(wants);
        }
        let poses: Vec<Pose> = self.agents.iter().map(|a| a.pose).collect();
        let positions: Vec<DVec2> = poses.iter().map(Pose::position).collect();
        let mut stats = std::mem::take(&mut self.last);
        self.engine
            .integrate_into(&self.density, t, &positions, &mut stats)?;
        let targets = stats.steering_targets();
        let adjacency = stats.adjacency();
        let estimates: Vec<DVec2> = self.controllers.iter().map(|c| c.estimate()).collect();
        let mut commands = Vec::with_capacity(self.agents.len());
        let mut errors = Vec::with_capacity(self.agents.len());
        for (k, controller) in self.controllers.iter_mut().enumerate() {
            let shared: Vec<DVec2> = adjacency[k]
                .iter()
                .map(|&l| estimates[l as usize])
                .collect();
            let obs = Observation {
                t,
                dt,
                pose: poses[k],
                target: targets[k],
                applied: self.applied[k],
                neighbour_estimates: &shared,
            };
            let command = self.agents[k].limits.apply(controller.command(&obs));
            let command = match &self.guard {
                Some(guard) => {
                    let safe = guard.filter(&self.agents[k], command, targets[k], dt);
                    self.interventions += u64::from(safe != command);
                    safe
                }
                None => command,
            };
            commands.push(command);
            let polar = Polar::new(poses[k], targets[k]);
            errors.push(match self.agents[k].model {
                Model::Unicycle => polar,
                Model::Holonomic => Polar {
                    psi: 0.0,
                    direction: 1.0,
                    ..polar
                },
            });
        }
        let truth: Vec<DVec2> = self.agents.iter().map(Agent::true_parameters).collect();
        let consensus_error = stats
            .neighbours
            .iter()
            .map(|&(k, l)| (estimates[k as usize] - estimates[l as usize]).length())
            .sum();
        let frame = *self.engine.frame();
        let view = StepView {
            step: self.step,
            t,
            dt,
            frame: &frame,
            poses: &poses,
            targets: &targets,
            errors: &errors,
            commands: &commands,
            estimates: &estimates,
            truth: &truth,
            consensus_error,
            stats: &stats,
            engine: &self.engine,
        };
        for o in observers.iter_mut() {
            o.observe(&view)?;
        }
        for (k, agent) in self.agents.iter_mut().enumerate() {
            self.applied[k] = Some(agent.step(commands[k], dt));
        }
        self.step += 1;
        self.last = stats;
        Ok(())
    }

    /// Runs all remaining steps of the scenario and summarises them (see
    /// [`summary::Summary`]); observers see every step and are finished at the end.
    pub fn run(&mut self, observers: &mut [&mut dyn Observer]) -> Result<summary::Summary> {
        self.run_until(observers, &mut |_| false)
    }

    /// Like [`Simulation::run`], but before every step `stop(steps_done)` is asked whether to
    /// stop there (a progress report can ride on it too). A run stopped that way still
    /// finishes its observers and returns the summary of the steps it ran, with
    /// `interrupted` set and `time_reached` the simulated time it got to.
    pub fn run_until(
        &mut self,
        observers: &mut [&mut dyn Observer],
        stop: &mut dyn FnMut(u64) -> bool,
    ) -> Result<summary::Summary> {
        let start = std::time::Instant::now();
        let first = self.step;
        let mut acc = summary::Accumulator::new(&self.scenario);
        let total = self.scenario.steps();
        let mut interrupted = false;
        while self.step < total {
            if stop(self.step) {
                interrupted = true;
                break;
            }
            let mut all: Vec<&mut dyn Observer> = Vec::with_capacity(observers.len() + 1);
            all.push(&mut acc);
            for o in observers.iter_mut() {
                all.push(&mut **o);
            }
            self.step(&mut all)?;
        }
        for o in observers.iter_mut() {
            o.finish()?;
        }
        let wall = start.elapsed().as_secs_f64();
        let mut summary = acc.finish(
            &self.scenario,
            self.engine.backend_name(),
            self.step - first,
            wall,
        );
        summary.interrupted = interrupted;
        summary.time_reached = self.step as f64 * self.scenario.dt;
        Ok(summary)
    }
}
