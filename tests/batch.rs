//! `BatchEngine`: a batch of independent worlds gives, world by world, what an `Engine` of
//! the same configuration gives for that world alone (bit for bit, on both backends), in one
//! submit and one read-back on the GPU; bad input fails the whole call before any work.

mod common;

use common::*;
use glam::DVec2;
use swarmcover::{Backend, BatchEngine, Density, Engine, EngineConfig, Grid, WorldStep};

fn config(backend: Backend) -> EngineConfig {
    EngineConfig::new(world10(), Grid::new(48, 40).unwrap()).backend(backend)
}

fn gpu_batch(worlds: usize) -> Option<BatchEngine> {
    match BatchEngine::new(config(Backend::Gpu), worlds) {
        Ok(b) => Some(b),
        Err(swarmcover::Error::NoAdapter { .. }) => {
            harness::skip_no_adapter("GPU batch");
            None
        }
        Err(e) => panic!("GPU batch failed: {e}"),
    }
}

/// Per world: its own density, time and swarm (sizes differ, one world has a single agent).
fn inputs(worlds: usize, seed: u64) -> Vec<(Density, f64, Vec<DVec2>)> {
    let world = world10();
    (0..worlds)
        .map(|w| {
            let spec = format!(
                "gauss:cx={},cy={},sigma2={},w=1 + uniform:value=0.02",
                1.0 + w as f64 % 8.0,
                2.0 + (w * 3) as f64 % 7.0,
                0.5 + 0.1 * w as f64
            );
            let n = [1usize, 5, 16, 40][w % 4];
            (
                Density::parse(&spec, &world).unwrap(),
                0.1 * w as f64,
                random_positions(&mut rng(seed + w as u64), &world, n),
            )
        })
        .collect()
}

fn steps(inputs: &[(Density, f64, Vec<DVec2>)]) -> Vec<WorldStep<'_>> {
    inputs
        .iter()
        .enumerate()
        .map(|(world, (density, t, positions))| WorldStep {
            world,
            density,
            t: *t,
            positions,
        })
        .collect()
}

/// Runs the batch three steps (agents moving) and checks it against one engine per world.
fn check_against_single_engines(batch: &mut BatchEngine, backend: Backend) {
    let b = batch.len();
    let mut singles: Vec<Engine> = (0..b)
        .map(|_| Engine::new(config(backend)).unwrap())
        .collect();
    let mut data = inputs(b, 40);
    for step in 0..3 {
        for (_, _, p) in &mut data {
            p.iter_mut()
                .for_each(|q| q.x = (q.x + 0.07 * step as f64).min(9.9));
        }
        let got = batch.integrate(&steps(&data)).unwrap();
        assert_eq!(got.len(), b);
        for (w, ((density, t, positions), stats)) in data.iter().zip(&got).enumerate() {
            let alone = singles[w].integrate(density, *t, positions).unwrap();
            assert_eq!(*stats, alone, "{backend:?} step {step}, world {w}");
        }
        if let Some(last) = batch.last_step_transfers() {
            assert_eq!(
                (last.submits, last.readbacks),
                (1, 1),
                "step {step}: {last:?}"
            );
        }
    }
}

fn cpu_batch_equals_one_engine_per_world() {
    let mut batch = BatchEngine::new(config(Backend::Cpu), 9).unwrap();
    assert_eq!(batch.transfers(), None);
    check_against_single_engines(&mut batch, Backend::Cpu);
}

fn gpu_batch_equals_one_engine_per_world_in_one_submit() {
    let Some(mut batch) = gpu_batch(9) else {
        return;
    };
    assert!(batch.backend_name().starts_with("gpu"));
    check_against_single_engines(&mut batch, Backend::Gpu);
}

fn gpu_batch_agrees_with_the_cpu_batch() {
    let Some(mut g) = gpu_batch(6) else {
        return;
    };
    let mut c = BatchEngine::new(config(Backend::Cpu), 6).unwrap();
    let data = inputs(6, 7);
    let a = g.integrate(&steps(&data)).unwrap();
    let r = c.integrate(&steps(&data)).unwrap();
    for (w, (x, y)) in a.iter().zip(&r).enumerate() {
        assert_eq!(x.neighbours, y.neighbours, "world {w}");
        for (k, (p, q)) in x.agents.iter().zip(&y.agents).enumerate() {
            assert_eq!(p.cells, q.cells, "world {w} agent {k}");
            assert!(
                rel(p.mass, q.mass) < 1e-6,
                "world {w} agent {k}: {p:?} vs {q:?}"
            );
            assert!(
                (p.centroid - q.centroid).length() < 1e-5,
                "world {w} agent {k}"
            );
        }
    }
}

fn a_subset_of_worlds_in_any_order_steps_only_those() {
    let mut batch = BatchEngine::new(config(Backend::Cpu), 4).unwrap();
    let mut single = Engine::new(config(Backend::Cpu)).unwrap();
    let data = inputs(4, 3);
    let mut s = steps(&data);
    s.swap(0, 3);
    s.truncate(2); // worlds 3 and 1
    let got = batch.integrate(&s).unwrap();
    assert_eq!(got.len(), 2);
    let (d, t, p) = &data[3];
    assert_eq!(got[0], single.integrate(d, *t, p).unwrap());
    let (d, t, p) = &data[1];
    assert_eq!(got[1], single.integrate(d, *t, p).unwrap());
    if let Some(mut g) = gpu_batch(4) {
        let got = g.integrate(&s).unwrap();
        let mut one = Engine::new(config(Backend::Gpu)).unwrap();
        let (d, t, p) = &data[1];
        assert_eq!(got[1], one.integrate(d, *t, p).unwrap());
    }
}

fn bad_input_fails_the_whole_call_naming_the_world() {
    let mut batch = BatchEngine::new(config(Backend::Cpu), 3).unwrap();
    let data = inputs(3, 1);
    let mut s = steps(&data);
    let mut nan = data[2].2.clone();
    nan[0].x = f64::NAN;
    s[2].positions = &nan;
    let err = batch.integrate(&s).unwrap_err();
    let e = err.to_string();
    assert!(
        e.contains("world 2") && e.to_lowercase().contains("finite"),
        "{e}"
    );
    // The world's own error, of the type one engine returns for the same input.
    let mut alone = Engine::new(config(Backend::Cpu)).unwrap();
    let own = alone.integrate(s[2].density, s[2].t, &nan).unwrap_err();
    match err {
        swarmcover::Error::InWorld { world, source } => {
            assert_eq!(world, 2);
            assert_eq!(source.to_string(), own.to_string());
            assert_eq!(
                std::mem::discriminant(&*source),
                std::mem::discriminant(&own)
            );
        }
        other => panic!("expected InWorld, got {other:?}"),
    }
    let mut s = steps(&data);
    s[1].world = 0;
    let e = batch.integrate(&s).unwrap_err().to_string();
    assert!(e.contains("world 0 asked twice"), "{e}");
    s[1].world = 3;
    let e = batch.integrate(&s).unwrap_err().to_string();
    assert!(e.contains("world 3 out of range"), "{e}");
    assert!(BatchEngine::new(config(Backend::Cpu), 0).is_err());
}

harness_main!(
    cpu_batch_equals_one_engine_per_world,
    gpu_batch_equals_one_engine_per_world_in_one_submit,
    gpu_batch_agrees_with_the_cpu_batch,
    a_subset_of_worlds_in_any_order_steps_only_those,
    bad_input_fails_the_whole_call_naming_the_world,
);
