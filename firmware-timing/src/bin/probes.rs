//! `adaptrack-probes`: the instructions of the tick's kernels on the Cortex-M4F, each on its own
//! between the markers, the core's next to the prototypes of `adaptrack_timing::proto`. For the
//! optimisation notes in docs/BENCHMARKS.md; not part of the timing test.
//!
//! Prints `probe NAME` before each measured region (one region per probe, in order). Run it under
//! QEMU with the plugin (`README.md`, "Where the instructions go").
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
    use core::panic::PanicInfo;

    use adaptrack::actor::LinearActor;
    use adaptrack::critic::{CriticSettings, QuadraticCritic};
    use adaptrack::{Algorithm, Mode, WingController, presets};
    use adaptrack_timing::markers::measured;
    use adaptrack_timing::proto;
    use cortex_m_rt::{ExceptionFrame, entry, exception};
    use cortex_m_semihosting::{debug, hio};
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

    #[inline(never)]
    fn critic_steps<const D: usize>(settings: &CriticSettings<f32>, label: &str) {
        let critic = QuadraticCritic::new(spd::<D>());
        let (z, zn) = (vector::<D>(-0.7, 0.3), vector::<D>(0.5, -0.2));
        say(label);
        black_box(measured((&critic, settings, &z, &zn), |(c, s, z, zn)| c.step(s, 1.0, z, zn, 0.25)));
    }

    #[inline(never)]
    fn proto_steps<const D: usize>(settings: &CriticSettings<f32>, label: &str) {
        let h = spd::<D>();
        let (z, zn) = (vector::<D>(-0.7, 0.3), vector::<D>(0.5, -0.2));
        say(label);
        black_box(measured((&h, settings, &z, &zn), |(h, s, z, zn)| {
            proto::step_upper(h, s.rate, s.normalized, s.discount, z, zn, 0.25)
        }));
    }

    #[inline(never)]
    fn greedy<const S: usize, const D: usize>(label: &str, proto_label: &str) {
        let critic = QuadraticCritic::new(spd::<D>());
        say(label);
        black_box(measured(&critic, |c| c.greedy_gain::<S, 1>(1e-8)));
        let h = spd::<D>();
        say(proto_label);
        black_box(measured(&h, |h| proto::greedy_gain_one::<S, D>(h, 1e-8)));
    }

    #[inline(never)]
    fn checks<const D: usize>(label_both: &str, label_within: &str) {
        let m = spd::<D>();
        say(label_both);
        black_box(measured(&m, |m| proto::all_finite(m) & proto::all_within(m, 1e12)));
        say(label_within);
        black_box(measured(&m, |m| proto::all_within(m, 1e12)));
    }

    #[inline(never)]
    fn selects<const D: usize>(labels: [&str; 4]) {
        let (a, b) = (spd::<D>(), spd::<D>() * 2.0);
        for (label, cond) in [(labels[0], true), (labels[1], false)] {
            let mut m = a;
            say(label);
            measured((&mut m, &b, cond), |(m, b, c)| *m = proto::pick(c, *b, *m));
            black_box(m);
        }
        for (label, cond) in [(labels[2], true), (labels[3], false)] {
            let mut m = a;
            say(label);
            measured((&mut m, &b, cond), |(m, b, c)| *m = proto::select_each(c, b, m));
            black_box(m);
        }
    }

    #[inline(never)]
    fn actor_step() {
        let actor = LinearActor::new(SMatrix::<f32, 1, 5>::from_fn(|_, j| 0.1 * j as f32));
        let target = SMatrix::<f32, 1, 5>::from_fn(|_, j| -0.2 * j as f32);
        let s = vector::<5>(1.0, 0.5);
        say("actor_step/1x5");
        black_box(measured((&actor, &target, &s), |(a, t, s)| a.step(t, s, 1e-4)));
    }

    #[inline(never)]
    fn ota2_tick() {
        let config = presets::wing_robust::<f32>(Mode::TrackerAndOptimizer, Algorithm::Modified);
        let Ok(mut c) = WingController::<f32>::try_new(config) else { fail("invalid config") };
        let x = SVector::<f32, 5>::from([40.0, 1.6, 0.8, -0.8, 0.2]);
        for k in 0..3 {
            black_box(c.tick(&x, 0.01 * k as f32));
        }
        say("tick/ota2");
        black_box(measured((&mut c, &x), |(c, x)| {
            let r = c.tick(x, 0.05);
            black_box(c);
            r
        }));
    }

    #[entry]
    fn main() -> ! {
        if let Ok(mut out) = hio::hstdout() {
            let _ = writeln!(out, "adaptrack-probes 1");
        }
        say("empty");
        black_box(measured(0u32, |x| x));

        let modified = presets::robust_learning::<f32>(Algorithm::Modified).critic;
        let direct = presets::robust_learning::<f32>(Algorithm::Direct).critic;
        critic_steps::<4>(&modified, "critic_step/4/modified");
        critic_steps::<6>(&modified, "critic_step/6/modified");
        critic_steps::<8>(&modified, "critic_step/8/modified");
        proto_steps::<4>(&modified, "proto_step_upper/4");
        proto_steps::<6>(&modified, "proto_step_upper/6");
        proto_steps::<8>(&modified, "proto_step_upper/8");
        critic_steps::<4>(&direct, "critic_step/4/direct");
        critic_steps::<6>(&direct, "critic_step/6/direct");
        critic_steps::<8>(&direct, "critic_step/8/direct");
        greedy::<3, 4>("greedy_gain/4", "proto_greedy_gain_one/4");
        greedy::<5, 6>("greedy_gain/6", "proto_greedy_gain_one/6");
        greedy::<7, 8>("greedy_gain/8", "proto_greedy_gain_one/8");
        checks::<4>("finite_and_within/4x4", "within/4x4");
        checks::<6>("finite_and_within/6x6", "within/6x6");
        selects::<6>(["pick/6x6/new", "pick/6x6/keep", "select_each/6x6/new", "select_each/6x6/keep"]);
        actor_step();
        ota2_tick();

        if let Ok(mut out) = hio::hstdout() {
            let _ = writeln!(out, "done");
        }
        debug::exit(debug::EXIT_SUCCESS);
        loop {
            cortex_m::asm::wfi();
        }
    }

    fn fail(message: &str) -> ! {
        if let Ok(mut err) = hio::hstderr() {
            let _ = writeln!(err, "adaptrack-probes: {message}");
        }
        debug::exit(debug::EXIT_FAILURE);
        loop {
            cortex_m::asm::wfi();
        }
    }

    #[panic_handler]
    fn panic(_info: &PanicInfo<'_>) -> ! {
        fail("panic")
    }

    #[allow(unsafe_code)]
    #[exception]
    unsafe fn HardFault(_frame: &ExceptionFrame) -> ! {
        fail("HardFault")
    }
}
