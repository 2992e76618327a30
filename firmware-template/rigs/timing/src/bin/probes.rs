//! `adaptrack-probes`: the instructions of the core's tick kernels on the Cortex-M4F, each on its
//! own between the markers (critic steps by algorithm and size, the recursive-least-squares step,
//! the greedy gain, the actor step, and one whole learning tick of OTA2 and of the `rls` preset).
//! For the "where the instructions go" notes in docs/BENCHMARKS.md; not part of the timing test.
//!
//! Prints `probe NAME` before each measured region (one region per probe, in order). Run it under
//! QEMU with the plugin (`README.md`, "Where the instructions go"). The inputs are fixed numbers,
//! not a trajectory: a kernel's count does not depend on them (the tick's work is data-independent
//! up to the few selects that the timing test bounds).
#![cfg_attr(target_os = "none", no_std, no_main)]
#![deny(unsafe_code)]

#[cfg(not(target_os = "none"))]
fn main() {
    eprintln!("adaptrack-probes runs on thumbv7em-none-eabihf under QEMU with the icount plugin (README.md)");
}

#[cfg(target_os = "none")]
mod firmware {
    use core::fmt::Write as _;
    use core::hint::black_box;

    use adaptrack::actor::LinearActor;
    use adaptrack::critic::{GradientSettings, QuadraticCritic, RlsSettings, quadratic_basis};
    use adaptrack::presets::{rls_learning, robust_learning};
    use adaptrack::{Algorithm, Mode};
    use adaptrack_timing::Plant as _;
    use adaptrack_timing::markers::measured;
    use adaptrack_timing::{RunController, WingPlant};
    use cortex_m_rt::entry;
    use cortex_m_semihosting::hio;
    use flexwing::presets::{self, WingController, WingRlsController};
    use nalgebra::{SMatrix, SVector};

    fn say(name: &str) {
        if let Ok(mut out) = hio::hstdout() {
            let _ = writeln!(out, "probe {name}");
        }
    }

    fn spd<const D: usize>() -> SMatrix<f32, D, D> {
        SMatrix::from_fn(|i, j| if i == j { 2.0 + i as f32 } else { 0.01 * (i + j) as f32 })
    }

    fn vector<const D: usize>(a: f32, b: f32) -> SVector<f32, D> {
        SVector::from_fn(|i, _| a + b * i as f32)
    }

    /// `QuadraticCritic::step` (Algorithm 1 or 2, as `settings` says) on a D x D critic.
    #[inline(never)]
    fn critic_step<const D: usize>(settings: &GradientSettings<f32>, label: &str) {
        let critic = QuadraticCritic::new(spd::<D>());
        let (z, zn) = (vector::<D>(-0.7, 0.3), vector::<D>(0.5, -0.2));
        say(label);
        black_box(measured((&critic, settings, &z, &zn), |(c, s, z, zn)| c.step(s, 1.0, z, zn, 0.25)));
    }

    /// `QuadraticCritic::rls_step` on a D x D critic with W = D (D + 1) / 2 weights.
    #[inline(never)]
    fn rls_step<const D: usize, const W: usize>(settings: &RlsSettings<f32>, label: &str) {
        let critic = QuadraticCritic::new(spd::<D>());
        let p = SMatrix::<f32, W, W>::identity();
        let (z, zn) = (vector::<D>(-0.7, 0.3), vector::<D>(0.5, -0.2));
        say(label);
        black_box(measured((&critic, settings, &p, &z, &zn), |(c, s, p, z, zn)| {
            c.rls_step::<W>(s, 1.0, p, z, zn, 0.25)
        }));
    }

    /// The quadratic basis of a D-vector (W entries), twice per RLS step.
    #[inline(never)]
    fn basis<const D: usize, const W: usize>(label: &str) {
        let z = vector::<D>(-0.7, 0.3);
        say(label);
        black_box(measured(&z, quadratic_basis::<f32, D, W>));
    }

    /// `QuadraticCritic::greedy_gain` for one control (S = D - 1 states).
    #[inline(never)]
    fn greedy<const S: usize, const D: usize>(label: &str) {
        let critic = QuadraticCritic::new(spd::<D>());
        say(label);
        black_box(measured(&critic, |c| c.greedy_gain::<S, 1>(1e-8)));
    }

    /// `LinearActor::step` (the paper's gradient step), 1 x 5.
    #[inline(never)]
    fn actor_step() {
        let actor = LinearActor::new(SMatrix::<f32, 1, 5>::from_fn(|_, j| 0.1 * j as f32));
        let target = SMatrix::<f32, 1, 5>::from_fn(|_, j| -0.2 * j as f32);
        let s = vector::<5>(1.0, 0.5);
        say("actor_step/1x5");
        black_box(measured((&actor, &target, &s), |(a, t, s)| a.step(t, s, 1e-4)));
    }

    /// One learning tick of `controller` on the nominal wing, after a few ticks from its start.
    #[inline(never)]
    fn tick<C: RunController<5>>(mut controller: C, label: &str) {
        let mut wing = WingPlant::nominal();
        for k in 0..10 {
            let r = controller.tick(&wing.measure(), wing.reference(k));
            wing.step(r.command[0]);
        }
        let (x, reference) = (wing.measure(), wing.reference(10));
        say(label);
        black_box(measured((&mut controller, &x, reference), |(c, x, r)| {
            let report = c.tick(x, r);
            black_box(c);
            report
        }));
    }

    #[entry]
    fn main() -> ! {
        if let Ok(mut out) = hio::hstdout() {
            let _ = writeln!(out, "adaptrack-probes 2");
        }
        say("empty");
        black_box(measured(0u32, |x| x));

        let modified = robust_learning::<f32>(Algorithm::Modified).critic;
        let direct = robust_learning::<f32>(Algorithm::Direct).critic;
        let rls = rls_learning::<f32>(0.9995, 1.0, 0.999, 0.1).critic;
        critic_step::<4>(&modified, "critic_step/4/modified");
        critic_step::<6>(&modified, "critic_step/6/modified");
        critic_step::<8>(&modified, "critic_step/8/modified");
        critic_step::<4>(&direct, "critic_step/4/direct");
        critic_step::<6>(&direct, "critic_step/6/direct");
        critic_step::<8>(&direct, "critic_step/8/direct");
        rls_step::<4, 10>(&rls, "rls_step/4/w10");
        rls_step::<6, 21>(&rls, "rls_step/6/w21");
        basis::<4, 10>("quadratic_basis/4");
        basis::<6, 21>("quadratic_basis/6");
        greedy::<3, 4>("greedy_gain/4");
        greedy::<5, 6>("greedy_gain/6");
        greedy::<7, 8>("greedy_gain/8");
        actor_step();

        let ota2 = presets::wing_robust::<f32>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        match WingController::<f32>::try_new(ota2) {
            Ok(c) => tick(c, "tick/ota2"),
            Err(e) => fail(format_args!("invalid ota2 configuration: {e}")),
        }
        match WingRlsController::<f32>::try_new(presets::wing_rls(Mode::TrackerOnly)) {
            Ok(c) => tick(c, "tick/rls-sta"),
            Err(e) => fail(format_args!("invalid rls-sta configuration: {e}")),
        }
        match WingRlsController::<f32>::try_new(presets::wing_rls(Mode::TrackerAndOptimizer)) {
            Ok(c) => tick(c, "tick/rls-ota"),
            Err(e) => fail(format_args!("invalid rls-ota configuration: {e}")),
        }

        if let Ok(mut out) = hio::hstdout() {
            let _ = writeln!(out, "done");
        }
        adaptrack_semihosting::exit(true)
    }

    /// Reports `message` on the semihosting stderr and exits with failure.
    fn fail(message: core::fmt::Arguments<'_>) -> ! {
        adaptrack_semihosting::fail("adaptrack-probes", message)
    }

    adaptrack_semihosting::fault_handlers!(fail);
}
