//! `TimerCallback` takes MuJoCo's global timer callback out of the process and puts it back,
//! and a native env steps with it set and without, to the same result. A test binary of its
//! own: the callback is process-wide, and no other env may step while it changes.
#![cfg(feature = "mujoco")]

use critic_envs::mujoco::TimerCallback;
use critic_envs::{Action, Env, make};
use mujoco_rs::mujoco_c::mjcb_time;

/// A timer callback such as Python's MuJoCo bindings leave set: counts its calls.
unsafe extern "C" fn counting_clock() -> f64 {
    CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed) as f64
}

static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// The observation after 20 steps of Hopper-v5 from seed 3, and the clock's calls meanwhile.
fn steps() -> (Vec<f64>, usize) {
    let mut env = make("Hopper-v5").unwrap();
    env.reset(Some(3)).unwrap();
    let before = CALLS.load(std::sync::atomic::Ordering::Relaxed);
    let mut obs = vec![];
    for t in 0..20 {
        let a = (0..3).map(|j| ((t + j) % 5) as f64 / 5.0 - 0.4).collect();
        obs = env.step(&Action::Box(a)).unwrap().obs;
    }
    (
        obs,
        CALLS.load(std::sync::atomic::Ordering::Relaxed) - before,
    )
}

#[test]
fn the_timer_callback_is_taken_out_and_put_back() {
    // SAFETY: this binary's only test; no env steps while the callback changes.
    unsafe { mjcb_time = Some(counting_clock) };
    let (with_clock, calls) = steps();
    assert!(calls > 0, "MuJoCo calls a set timer callback on every step");

    // SAFETY: as above.
    let taken = unsafe { TimerCallback::take() };
    assert!(taken.was_set());
    assert!(unsafe { mjcb_time }.is_none());
    let (without, calls) = steps();
    assert_eq!(calls, 0, "no clock calls once the callback is out");
    assert_eq!(
        without, with_clock,
        "the timers change nothing the env computes"
    );

    // SAFETY: as above.
    unsafe { taken.restore() };
    let restored = unsafe { mjcb_time }.map(|f| f as *const () as usize);
    assert_eq!(restored, Some(counting_clock as *const () as usize));
    // SAFETY: as above.
    let (first, second) = unsafe { (TimerCallback::take(), TimerCallback::take()) };
    assert!(
        first.was_set() && !second.was_set(),
        "nothing is left to take twice"
    );
}
