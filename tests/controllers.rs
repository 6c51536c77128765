//! Closed-loop tests of the agents and controllers (CPU backend, small grids, seconds each).
//!
//! Tolerances reached (dt = 0.01 s, RK4), asserted below:
//! - static targets, b = (1, 1): `V = e^2/2 + psi^2/2` never increases (relative 1e-9) and
//!   after 30 s `e < 1e-3 m`, `|psi| < 1e-3 rad` for baseline and FL;
//! - target 2 m behind: reached (e < 1e-3 m) driving backwards only (u < 1e-6 m/s), the
//!   heading turns by less than 1 rad (baseline 0.74, a U-turn would be pi);
//! - b = (1, 1), `a_hat(0) = a`: BGF's first command equals FL's exactly; with `chi0 = 0`
//!   whole closed-loop trajectories agree to 1e-6 m (measured 2e-9 m); with the printed
//!   `chi0 = 0.1` the first-trigger integrals of sum e^2 agree within 3 % (16.58 vs 16.29);
//! - persistent excitation (target on a circle), `paper-tuned`: `|a_hat - a| < 0.005` after
//!   60 s for b = (0.7, 1.3) and (1.3, 0.7) (measured 7e-4), and `||P|| <= k0` at every step;
//! - consensus (printed gains, P0 = 0.1 I): disagreement of estimates started apart falls
//!   below 1e-3 of its start in 20 s with eta = 3 (measured 3.96 -> 9e-6), and stays above
//!   50 % with eta = 0 (3.96 -> 2.59);
//! - headline (64 x 64 grid, 60 s, two triggers, `paper-tuned`, seeds 1 and 3): with
//!   b = (0.7, 1.3) BGF's integral of sum e^2 is below 0.85 x FL's (measured 27.3 vs 39.2 and
//!   28.2 vs 34.7 m^2 s; over seeds 1-8 the ratio was 0.60-0.81); with b = (1.3, 0.7) FL
//!   reverses direction more than 1000 times (1700-3200 over seeds 1-8) with |w| spikes above
//!   500 rad/s (700-4000) while BGF reverses fewer than 100 times (10-21), keeps |w| < 50
//!   rad/s (4-15) and |u| < 20 m/s and settles after every trigger. (FL's distance loop
//!   still converges there, `e' = -b1 k_e e`, so its integral of e^2 is not worse than BGF's.)

use glam::DVec2;
use rand::{Rng, SeedableRng};
use swarmcover::agents::{Agent, Command, Limits, Model, Pose};
use swarmcover::control::bgf::spectral_norm;
use swarmcover::control::{
    build, Baseline, BaselineParams, Bgf, BgfParams, Controller, ControllerConfig, ControllerKind,
    Fl, Observation, Polar, Shaping,
};
use swarmcover::scenario::{presets, Overrides, Scenario};
use swarmcover::sim::summary::Summary;
use swarmcover::sim::{Observer, Simulation, StepView};
use swarmcover::Backend;

const DT: f64 = 0.01;

/// Drives one agent with `c` towards `target(t)` for `steps` steps; `f` sees every step.
fn drive(
    c: &mut dyn Controller,
    agent: &mut Agent,
    target: impl Fn(f64) -> DVec2,
    steps: usize,
    mut f: impl FnMut(&Agent, Command, DVec2),
) {
    let mut applied = None;
    for n in 0..steps {
        let t = n as f64 * DT;
        let obs = Observation {
            t,
            dt: DT,
            pose: agent.pose,
            target: target(t),
            applied,
            neighbour_estimates: &[],
        };
        let cmd = c.command(&obs);
        f(agent, cmd, target(t));
        applied = Some(agent.step(cmd, DT));
    }
}

fn unicycle(x: f64, y: f64, phi: f64, b: DVec2) -> Agent {
    Agent::new(Pose::new(x, y, phi), b, Limits::default(), Model::Unicycle)
}

#[test]
fn lyapunov_decreases_on_static_targets_for_baseline_and_fl() {
    let target = DVec2::new(5.0, 5.0);
    let starts = [
        (1.0, 1.0, 0.0),
        (8.0, 2.0, 2.5),
        (5.0, 9.0, -1.0),
        (2.0, 5.0, 1.5),  // target almost abeam (psi near pi/2)
        (7.0, 5.0, 0.1),  // target behind: reverse
        (5.0, 5.5, -0.3), // close
    ];
    let laws: Vec<Box<dyn Fn() -> Box<dyn Controller>>> = vec![
        Box::new(|| Box::new(Baseline::new(BaselineParams::default()))),
        Box::new(|| Box::new(Fl::new(Shaping::default()))),
    ];
    for make in &laws {
        for &(x, y, phi) in &starts {
            let mut c = make();
            let name = c.name();
            let mut a = unicycle(x, y, phi, DVec2::ONE);
            let mut last = f64::INFINITY;
            drive(
                c.as_mut(),
                &mut a,
                |_| target,
                3000,
                |agent, _, tg| {
                    let p = Polar::new(agent.pose, tg);
                    let v = 0.5 * (p.e * p.e + p.psi * p.psi);
                    assert!(
                        v <= last * (1.0 + 1e-9) + 1e-15,
                        "{name}: V rose from {last} to {v} at {:?}",
                        agent.pose
                    );
                    last = v;
                },
            );
            let p = Polar::new(a.pose, target);
            assert!(p.e < 1e-3 && p.psi.abs() < 1e-3, "{}: {p:?}", c.name());
        }
    }
}

#[test]
fn reverse_driving_reaches_a_target_behind_without_u_turn() {
    let target = DVec2::new(3.0, 5.3);
    let laws: Vec<Box<dyn Controller>> = vec![
        Box::new(Baseline::new(BaselineParams::default())),
        Box::new(Fl::new(Shaping::default())),
        Box::new(Bgf::new(Shaping::default(), BgfParams::tuned())),
    ];
    for mut c in laws {
        let name = c.name();
        let mut a = unicycle(5.0, 5.0, 0.0, DVec2::ONE);
        let mut max_phi: f64 = 0.0;
        drive(
            c.as_mut(),
            &mut a,
            |_| target,
            3000,
            |agent, cmd, _| {
                max_phi = max_phi.max(agent.pose.phi.abs());
                if let Command::Unicycle { u, .. } = cmd {
                    assert!(u < 1e-6, "{name} drove forwards: u = {u}");
                }
            },
        );
        // A U-turn would turn the heading by pi; reversing keeps it within a radian.
        assert!(max_phi < 1.0, "{name}: heading swung to {max_phi}");
        assert!((a.pose.position() - target).length() < 1e-3, "{}", c.name());
    }
}

#[test]
fn commands_and_states_stay_finite_in_degenerate_cases() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let configs = [
        ControllerConfig {
            kind: ControllerKind::Baseline,
            ..Default::default()
        },
        ControllerConfig {
            kind: ControllerKind::Fl,
            ..Default::default()
        },
        ControllerConfig::default(),
        ControllerConfig {
            bgf: BgfParams::tuned(),
            ..Default::default()
        },
        ControllerConfig {
            kind: ControllerKind::Lloyd,
            ..Default::default()
        },
    ];
    for cfg in &configs {
        let mut c = build(cfg);
        let mut a = Agent::new(
            Pose::new(5.0, 5.0, std::f64::consts::FRAC_PI_2),
            DVec2::new(1.3, 0.7),
            Limits::default(),
            cfg.kind.model(),
        );
        // On the target, exactly abeam (psi = +-pi/2), a hair past it, then random jumps.
        let p = a.pose.position();
        let fixed = [
            p,
            p + DVec2::new(1.0, 0.0),
            p + DVec2::new(-1.0, 1e-13),
            p + DVec2::new(1e-12, 0.0),
        ];
        let targets: Vec<DVec2> = (0..2000)
            .map(|n| {
                if n < 40 {
                    fixed[n / 10]
                } else {
                    DVec2::new(rng.random_range(0.0..10.0), rng.random_range(0.0..10.0))
                }
            })
            .collect();
        let mut applied = None;
        for (n, &target) in targets.iter().enumerate() {
            let obs = Observation {
                t: n as f64 * DT,
                dt: DT,
                pose: a.pose,
                target,
                applied,
                neighbour_estimates: &[DVec2::new(0.8, 1.2)],
            };
            let cmd = c.command(&obs);
            match cmd {
                Command::Unicycle { u, w } => assert!(u.is_finite() && w.is_finite()),
                Command::Velocity(v) => assert!(v.is_finite()),
            }
            applied = Some(a.step(cmd, DT));
            assert!(a.pose.is_finite(), "{}: {:?}", c.name(), a.pose);
            assert!(c.estimate().is_finite());
        }
    }
}

#[test]
fn bgf_with_exact_estimates_commands_what_fl_commands() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for _ in 0..200 {
        let pose = Pose::new(
            rng.random_range(0.0..10.0),
            rng.random_range(0.0..10.0),
            rng.random_range(-3.0..3.0),
        );
        let target = DVec2::new(rng.random_range(0.0..10.0), rng.random_range(0.0..10.0));
        let obs = Observation {
            t: 0.0,
            dt: DT,
            pose,
            target,
            applied: None,
            neighbour_estimates: &[],
        };
        let f = Fl::new(Shaping::default()).command(&obs);
        let b = Bgf::new(Shaping::default(), BgfParams::default()).command(&obs);
        assert_eq!(f, b);
    }
}

/// A small `preset` scenario: `grid` x `grid`, `duration` s, gains `b`, controller `kind`.
fn small(preset: &str, grid: u32, duration: f64, b: [f64; 2], kind: ControllerKind) -> Scenario {
    let mut s = presets::preset(preset).unwrap();
    s.apply(&Overrides {
        controller: Some(kind),
        grid: Some(grid),
        duration: Some(duration),
        gains: Some(b),
        ..Default::default()
    })
    .unwrap();
    s
}

/// Runs `s` on the CPU; returns the summary and the poses of every step.
fn run_recording(
    s: Scenario,
    controllers: Option<Vec<Box<dyn Controller>>>,
) -> (Summary, Vec<Vec<Pose>>) {
    let mut sim = match controllers {
        Some(c) => Simulation::with_controllers(s, Backend::Cpu, c).unwrap(),
        None => Simulation::new(s, Backend::Cpu).unwrap(),
    };
    let mut poses = Vec::new();
    let mut rec = |v: &StepView<'_>| {
        poses.push(v.poses.to_vec());
        Ok(())
    };
    let summary = sim.run(&mut [&mut rec as &mut dyn Observer]).unwrap();
    (summary, poses)
}

#[test]
fn fl_and_bgf_coincide_with_nominal_gains_and_exact_estimates() {
    // Without the tracking term (chi0 = 0) nothing moves a_hat away from a = (1, 1):
    // the prediction error is zero and all estimates agree, so BGF is FL.
    let fl = small("paper", 64, 30.0, [1.0, 1.0], ControllerKind::Fl);
    let mut bgf = small("paper-tuned", 64, 30.0, [1.0, 1.0], ControllerKind::Bgf);
    bgf.name = fl.name.clone();
    bgf.controller.bgf.chi0 = 0.0;
    let (sf, pf) = run_recording(fl.clone(), None);
    let (sb, pb) = run_recording(bgf, None);
    let max_dev = pf
        .iter()
        .zip(&pb)
        .flat_map(|(a, b)| {
            a.iter()
                .zip(b)
                .map(|(p, q)| (p.position() - q.position()).length())
        })
        .fold(0.0, f64::max);
    eprintln!(
        "chi0 = 0: max deviation {max_dev} m, final aerr {}",
        sb.final_max_aerr
    );
    assert!(max_dev < 1e-6, "trajectories differ by {max_dev} m");
    assert!(sb.final_max_aerr < 1e-6, "{}", sb.final_max_aerr);
    assert!((sf.integral_e2 - sb.integral_e2).abs() < 1e-6 * sf.integral_e2);

    // With the printed chi0 the tracking term raises the gains while errors persist, so
    // the runs drift apart slowly; over the first trigger they still agree closely.
    let bgf = small("paper", 64, 30.0, [1.0, 1.0], ControllerKind::Bgf);
    let (sb, _) = run_recording(bgf, None);
    let rel = (sb.integral_e2 - sf.integral_e2).abs() / sf.integral_e2;
    eprintln!(
        "chi0 = 0.1: FL {} vs BGF {}",
        sf.integral_e2, sb.integral_e2
    );
    assert!(
        rel < 0.03,
        "FL {} vs BGF {}",
        sf.integral_e2,
        sb.integral_e2
    );
}

#[test]
fn bgf_estimates_converge_under_persistent_excitation() {
    for b in [DVec2::new(0.7, 1.3), DVec2::new(1.3, 0.7)] {
        let params = BgfParams::tuned();
        let mut c = Bgf::new(Shaping::default(), params);
        let mut a = unicycle(5.0, 3.0, 0.0, b);
        let circle = |t: f64| DVec2::new(5.0, 5.0) + DVec2::from_angle(0.4 * t) * 2.0;
        let mut max_norm: f64 = 0.0;
        let mut bgf_norms = Vec::new();
        let mut applied = None;
        for n in 0..6000 {
            let t = n as f64 * DT;
            let obs = Observation {
                t,
                dt: DT,
                pose: a.pose,
                target: circle(t),
                applied,
                neighbour_estimates: &[],
            };
            let cmd = c.command(&obs);
            applied = Some(a.step(cmd, DT));
            let norm = spectral_norm(c.gain());
            max_norm = max_norm.max(norm);
            bgf_norms.push(norm);
        }
        let err = (c.estimate() - a.true_parameters()).length();
        eprintln!("b = {b}: |a_hat - a| = {err}, max ||P|| = {max_norm}");
        assert!(
            err < 0.005,
            "b = {b}: a_hat = {}, a = {}",
            c.estimate(),
            a.true_parameters()
        );
        assert!(
            max_norm <= params.k0 * (1.0 + 1e-9),
            "||P|| reached {max_norm}"
        );
    }
}

/// Runs BGF agents started with estimates `spread` apart; returns (start, end) consensus error.
fn consensus_run(eta: f64) -> (f64, f64) {
    let mut s = small("paper", 64, 20.0, [1.0, 1.0], ControllerKind::Bgf);
    s.controller.bgf.eta = eta;
    // The printed P0 = diag(0.01, 0.2) shrinks to ||P|| = k0 = 0.1, leaving P11 = 0.005 and
    // a consensus time constant of tens of seconds for a1; start at P0 = 0.1 I instead.
    s.controller.bgf.p0 = [0.1, 0.1];
    let controllers: Vec<Box<dyn Controller>> = (0..s.agents.count)
        .map(|k| {
            let a0 = DVec2::new(0.6 + 0.2 * k as f64, 1.4 - 0.2 * k as f64);
            Box::new(Bgf::new(s.controller.shaping, s.controller.bgf).with_estimate(a0))
                as Box<dyn Controller>
        })
        .collect();
    let mut sim = Simulation::with_controllers(s, Backend::Cpu, controllers).unwrap();
    let mut first = None;
    let mut rec = |v: &StepView<'_>| {
        first.get_or_insert(v.consensus_error);
        Ok(())
    };
    let summary = sim.run(&mut [&mut rec as &mut dyn Observer]).unwrap();
    (first.unwrap(), summary.final_consensus_error)
}

#[test]
fn consensus_shrinks_the_disagreement_of_estimates() {
    let (start, end) = consensus_run(3.0);
    let (start0, end0) = consensus_run(0.0);
    eprintln!("consensus: eta = 3: {start} -> {end}; eta = 0: {start0} -> {end0}");
    assert!(start > 0.5, "estimates did not start apart: {start}");
    assert!(end < 1e-3 * start, "eta = 3: {start} -> {end}");
    assert!(end0 > 0.5 * start0, "eta = 0: {start0} -> {end0}");
}

/// Seeds of the headline runs (seed 3 is the least favourable to BGF of seeds 1-8).
const HEADLINE_SEEDS: [u64; 2] = [1, 3];

/// FL and BGF summaries of the reduced headline scenario with gains `b` and `seed`.
fn headline(b: [f64; 2], seed: u64) -> (Summary, Summary) {
    let run = |kind| {
        let mut s = small("paper-tuned", 64, 60.0, b, kind);
        s.seed = seed;
        run_recording(s, None).0
    };
    (run(ControllerKind::Fl), run(ControllerKind::Bgf))
}

#[test]
fn headline_bgf_tracks_better_than_fl_with_mismatched_gains() {
    for seed in HEADLINE_SEEDS {
        let (sf, sb) = headline([0.7, 1.3], seed);
        eprintln!(
            "seed {seed}, b = (0.7, 1.3): FL {} vs BGF {} (aerr {})",
            sf.integral_e2, sb.integral_e2, sb.final_max_aerr
        );
        assert!(
            sb.integral_e2 < 0.85 * sf.integral_e2,
            "seed {seed}: BGF {} vs FL {}",
            sb.integral_e2,
            sf.integral_e2
        );
        assert!(sb.final_max_aerr < 0.2, "{}", sb.final_max_aerr);
    }
}

#[test]
fn headline_fl_heading_loop_degrades_with_b1_above_b2_while_bgf_stays_bounded() {
    for seed in HEADLINE_SEEDS {
        let (sf, sb) = headline([1.3, 0.7], seed);
        eprintln!(
            "seed {seed}, b = (1.3, 0.7): FL reversals {} max|u| {} max|w| {} int {}; \
             BGF reversals {} max|u| {} max|w| {} int {} aerr {}",
            sf.reversals,
            sf.max_abs_u,
            sf.max_abs_w,
            sf.integral_e2,
            sb.reversals,
            sb.max_abs_u,
            sb.max_abs_w,
            sb.integral_e2,
            sb.final_max_aerr
        );
        assert!(sf.reversals > 1000, "FL reversals {}", sf.reversals);
        assert!(sf.max_abs_w > 500.0, "FL max |w| {}", sf.max_abs_w);
        assert!(sb.reversals < 100, "BGF reversals {}", sb.reversals);
        assert!(
            sb.max_abs_w < 50.0 && sb.max_abs_u < 20.0,
            "{} {}",
            sb.max_abs_u,
            sb.max_abs_w
        );
        assert!(
            sb.triggers.iter().all(|w| w.settling_time.is_some()),
            "{:?}",
            sb.triggers
        );
    }
}

#[test]
fn lloyd_swarm_descends_the_coverage_cost() {
    let mut s = presets::preset("swarm").unwrap();
    s.apply(&Overrides {
        agents: Some(40),
        grid: Some(64),
        duration: Some(20.0),
        ..Default::default()
    })
    .unwrap();
    let mut sim = Simulation::new(s, Backend::Cpu).unwrap();
    let mut costs = Vec::new();
    let mut rec = |v: &StepView<'_>| {
        costs.push(v.stats.total_cost);
        Ok(())
    };
    let summary = sim.run(&mut [&mut rec as &mut dyn Observer]).unwrap();
    let (first, last) = (costs[0], *costs.last().unwrap());
    eprintln!(
        "cost {first} -> {last}, final max e {}",
        summary.final_max_e
    );
    assert!(last < 0.7 * first, "cost {first} -> {last}");
    assert!(summary.final_max_e < 0.05, "{}", summary.final_max_e);
    assert_eq!(summary.max_abs_w, 0.0);
}

#[test]
fn runs_are_deterministic() {
    let s = small("paper-tuned", 32, 5.0, [0.7, 1.3], ControllerKind::Bgf);
    let (a, pa) = run_recording(s.clone(), None);
    let (b, pb) = run_recording(s, None);
    assert_eq!(pa, pb);
    assert_eq!(a.integral_e2, b.integral_e2);
    assert_eq!(a.triggers, b.triggers);
}

#[test]
fn an_observer_can_switch_label_readback_on() {
    struct Labels {
        from_step: u64,
        seen: Vec<Option<usize>>,
        next: u64,
    }
    impl Observer for Labels {
        fn wants_labels(&self) -> bool {
            self.next >= self.from_step
        }
        fn observe(&mut self, v: &StepView<'_>) -> swarmcover::Result<()> {
            self.seen.push(v.stats.labels.as_ref().map(Vec::len));
            self.next = v.step + 1;
            Ok(())
        }
    }
    let s = small("paper", 32, 0.05, [1.0, 1.0], ControllerKind::Fl);
    let mut sim = Simulation::new(s, Backend::Cpu).unwrap();
    let mut obs = Labels {
        from_step: 2,
        seen: Vec::new(),
        next: 0,
    };
    sim.run(&mut [&mut obs as &mut dyn Observer]).unwrap();
    assert_eq!(obs.seen, [None, None, Some(1024), Some(1024), Some(1024)]);
}
