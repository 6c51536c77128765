//! Many small independent worlds stepped together: [`BatchEngine`].
//!
//! Input: per world a density, a time and agent positions, for any subset of the batch's
//! worlds (each at most once). Output: per world the same [`CellStats`] as an [`Engine`]
//! of the same configuration would return for that world alone, in the order asked.
//! On the CPU the worlds run in parallel with rayon; on the GPU every world keeps its own
//! buffers on one shared device (pipelines compiled once, see [`GpuContext::stage_pipeline`]),
//! and a batched step records every world's passes into one command encoder, copies every
//! world's compact records into one staging buffer, and is one submit and one read-back in
//! all (per-world dispatches in one encoder, rather than one dispatch over a world index:
//! the worlds' densities, agent counts and label methods then stay independent).
//! Every world's input is checked before any work, so a bad one fails the whole call with
//! its index named and changes nothing.

use super::cpu::CpuBackend;
use super::gpu::GpuBackend;
use super::plan::TransferCounts;
use super::{checked_step, Backend, Engine, EngineConfig};
use crate::density::{Density, ResolvedDensity};
use crate::error::{Error, Result};
use crate::gpu::buffers::Staging;
use crate::gpu::GpuContext;
use crate::integrals::CellStats;
use crate::world::Frame;
use glam::DVec2;
use rayon::prelude::*;

/// One world's input to [`BatchEngine::integrate`].
#[derive(Clone, Copy, Debug)]
pub struct WorldStep<'a> {
    /// Which world of the batch (0-based).
    pub world: usize,
    /// Its density.
    pub density: &'a Density,
    /// Its time (s).
    pub t: f64,
    /// Its agents' positions (m).
    pub positions: &'a [DVec2],
}

enum Worlds {
    Cpu(Vec<CpuBackend>),
    Gpu(Box<GpuWorlds>),
}

struct GpuWorlds {
    ctx: GpuContext,
    worlds: Vec<GpuBackend>,
    staging: Staging,
    /// The batch's own submits and read-backs (the worlds count their rare extra ones).
    own: TransferCounts,
    last_step: TransferCounts,
}

impl GpuWorlds {
    fn total(&self) -> TransferCounts {
        self.worlds
            .iter()
            .fold(self.own, |t, w| t.plus(&w.transfers()))
    }
}

/// A batch of independent worlds with one grid and one configuration; see the module docs.
pub struct BatchEngine {
    config: EngineConfig,
    frame: Frame,
    worlds: Worlds,
}

impl std::fmt::Debug for BatchEngine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BatchEngine")
            .field("backend", &self.backend_name())
            .field("worlds", &self.len())
            .field("frame", &self.frame)
            .finish_non_exhaustive()
    }
}

impl BatchEngine {
    /// `worlds` worlds of `config`'s world and grid. `Backend::Auto` and `Backend::Gpu` choose
    /// as [`Engine::new`] does; on the GPU all worlds share one device.
    pub fn new(config: EngineConfig, worlds: usize) -> Result<BatchEngine> {
        if worlds == 0 {
            return Err(Error::Input("a batch needs at least one world".into()));
        }
        let frame = Frame::new(config.world, config.grid)?;
        // One probe engine picks the backend (and checks one world's memory) as Engine::new.
        let probe = Engine::new(config.clone())?;
        let cells = config.grid.cells();
        let cpu = probe.adapter().is_none();
        crate::memory::check(
            &format!(
                "{worlds} worlds of {}x{} cells on the {} backend",
                config.grid.width,
                config.grid.height,
                if cpu { "CPU" } else { "GPU" }
            ),
            // The worlds' cells, and the program's fixed allowance once.
            crate::memory::engine_bytes(cells.saturating_mul(worlds), cpu),
        )?;
        let worlds = match probe.gpu_context() {
            None => Worlds::Cpu(
                (0..worlds)
                    .map(|_| CpuBackend::new(&frame))
                    .collect::<Result<Vec<_>>>()?,
            ),
            Some(ctx) => {
                let ctx = ctx.clone();
                let worlds = (0..worlds)
                    .map(|_| GpuBackend::new(ctx.clone(), frame))
                    .collect::<Result<Vec<_>>>()?;
                Worlds::Gpu(Box::new(GpuWorlds {
                    staging: Staging::new(&ctx, "batch read-back")?,
                    ctx,
                    worlds,
                    own: TransferCounts::default(),
                    last_step: TransferCounts::default(),
                }))
            }
        };
        Ok(BatchEngine {
            config: EngineConfig {
                backend: if cpu { Backend::Cpu } else { Backend::Gpu },
                ..config
            },
            frame,
            worlds,
        })
    }

    /// Worlds in the batch.
    pub fn len(&self) -> usize {
        match &self.worlds {
            Worlds::Cpu(w) => w.len(),
            Worlds::Gpu(g) => g.worlds.len(),
        }
    }

    /// Always false: a batch has at least one world.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The world and grid every world shares.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// The configuration, with the backend resolved (`Cpu` or `Gpu`).
    pub fn config(&self) -> &EngineConfig {
        &self.config
    }

    /// Where the batch runs, as [`Engine::backend_name`] says it.
    pub fn backend_name(&self) -> String {
        match &self.worlds {
            Worlds::Cpu(_) => "cpu (f64 reference, rayon)".to_string(),
            Worlds::Gpu(g) => format!("gpu: {}", g.ctx.adapter),
        }
    }

    /// GPU submits, read-backs and bytes since the batch was opened (`None` on the CPU).
    pub fn transfers(&self) -> Option<TransferCounts> {
        match &self.worlds {
            Worlds::Gpu(g) => Some(g.total()),
            Worlds::Cpu(_) => None,
        }
    }

    /// The same for the last [`BatchEngine::integrate`] call (`None` on the CPU).
    pub fn last_step_transfers(&self) -> Option<TransferCounts> {
        match &self.worlds {
            Worlds::Gpu(g) => Some(g.last_step),
            Worlds::Cpu(_) => None,
        }
    }

    /// Integrates every world in `steps` (each index at most once, any order); returns one
    /// [`CellStats`] per entry of `steps`, in its order. Refused before any work when an
    /// index is out of range or repeated, or any world's input is one [`Engine::integrate`]
    /// refuses (the error names the world).
    pub fn integrate(&mut self, steps: &[WorldStep<'_>]) -> Result<Vec<CellStats>> {
        let len = self.len();
        let mut seen = vec![false; len];
        let mut resolved = Vec::with_capacity(steps.len());
        for s in steps {
            if s.world >= len {
                return Err(Error::Input(format!(
                    "world {} out of range: the batch has {len}",
                    s.world
                )));
            }
            if std::mem::replace(&mut seen[s.world], true) {
                return Err(Error::Input(format!(
                    "world {} asked twice in one step",
                    s.world
                )));
            }
            resolved.push(
                checked_step(&self.frame, s.density, s.t, s.positions)
                    .map_err(|e| in_world(s.world, e))?,
            );
        }
        let plan = self.config.plan();
        let frame = self.frame;
        match &mut self.worlds {
            Worlds::Cpu(backends) => {
                let mut slot: Vec<Option<usize>> = vec![None; len];
                for (k, s) in steps.iter().enumerate() {
                    slot[s.world] = Some(k);
                }
                let mut out: Vec<(usize, CellStats)> = backends
                    .par_iter_mut()
                    .enumerate()
                    .filter_map(|(w, b)| slot[w].map(|k| (k, b)))
                    .map(|(k, b)| {
                        (
                            k,
                            b.integrate(&frame, &plan, &resolved[k], steps[k].positions),
                        )
                    })
                    .collect();
                out.sort_by_key(|(k, _)| *k);
                Ok(out.into_iter().map(|(_, s)| s).collect())
            }
            Worlds::Gpu(g) => {
                let before = g.total();
                let result = integrate_gpu(g, &plan, steps, &resolved);
                g.last_step = g.total().since(&before);
                result
            }
        }
    }
}

/// Every world's passes in one encoder, their results in one staging buffer, one submit.
fn integrate_gpu(
    g: &mut GpuWorlds,
    plan: &super::plan::StepPlan,
    steps: &[WorldStep<'_>],
    resolved: &[ResolvedDensity<'_>],
) -> Result<Vec<CellStats>> {
    let mut encoder = g.ctx.device.create_command_encoder(&Default::default());
    let mut pending = Vec::with_capacity(steps.len());
    let mut offset = 0u64;
    for (s, r) in steps.iter().zip(resolved) {
        let p = g.worlds[s.world].encode_step(&mut encoder, plan, r, s.positions)?;
        let at = offset;
        offset += p.layout.total();
        pending.push((at, p));
    }
    g.staging.ensure(&g.ctx, offset)?;
    let dst = g.staging.buffer().clone();
    for (s, (at, p)) in steps.iter().zip(&pending) {
        g.worlds[s.world].copy_results(&mut encoder, &dst, *at, &p.layout);
    }
    g.ctx.queue.submit([encoder.finish()]);
    g.own.submits += 1;
    let data = g.staging.read(&g.ctx, offset)?;
    g.own.readbacks += 1;
    g.own.readback_bytes += offset;
    let words: &[u32] = bytemuck::cast_slice(&data);
    steps
        .iter()
        .zip(resolved)
        .zip(pending)
        .map(|((s, r), (at, p))| {
            let slice = &words[(at / 4) as usize..((at + p.layout.total()) / 4) as usize];
            g.worlds[s.world]
                .decode_step(p, slice, plan, r, s.positions)
                .map_err(|e| in_world(s.world, e))
        })
        .collect()
}

/// `e` as world `world`'s error ([`Error::InWorld`]), its type kept.
fn in_world(world: usize, e: Error) -> Error {
    Error::InWorld {
        world,
        source: Box::new(e),
    }
}
