//! Videos of Gymnasium envs: a `Hopper-v5` made for rendering gives Gymnasium's 480x480
//! pictures through a headless OpenGL backend, and an episode of them writes a GIF that
//! decodes; envs made without a render mode give `None`.
//!
//! Needs the project's venv (`bash scripts/setup-python.sh`). Where no OpenGL backend works
//! (no EGL or OSMesa library), the rendering tests print `SKIPPED [opengl]` with the reason and pass.
#![cfg(feature = "gymnasium")]

#[path = "../../tests/support/skip.rs"]
mod skip;

use std::path::Path;

use critic_envs::gymnasium::{GymEnv, python_setup, with_python};
use critic_envs::video::{record_episode, write_gif};
use critic_envs::{Action, Env, EnvError, Frame, make, make_for_render};
use pyo3::prelude::*;

fn setup() {
    if let Err(e) = python_setup(None) {
        panic!("{e}");
    }
}

/// Whether the machine has a headless OpenGL library MuJoCo can render with (EGL or OSMesa),
/// judged from the dynamic linker's cache, not from the error under test.
fn gl_libraries_present() -> bool {
    std::process::Command::new("ldconfig")
        .arg("-p")
        .output()
        .map(|o| {
            let libs = String::from_utf8_lossy(&o.stdout);
            libs.contains("libEGL.so.1") || libs.contains("libOSMesa")
        })
        .unwrap_or(false)
}

/// Whether a render error is the machine lacking OpenGL (then the test skips) rather than a bug.
/// Where an EGL or OSMesa library is installed, rendering must work: no skip.
fn no_opengl(err: &EnvError) -> bool {
    let message = err.to_string();
    !gl_libraries_present()
        && matches!(err, EnvError::Python(_))
        && [
            "OpenGL",
            "EGL",
            "OSMesa",
            "GLFW",
            "glfw",
            "platform library",
            "gl_context",
        ]
        .iter()
        .any(|needle| {
            message
                .split("MuJoCo renders with OpenGL")
                .next()
                .unwrap()
                .contains(needle)
        })
}

/// The first frame of a reset `Hopper-v5` made for rendering, or `None` (after printing why)
/// when this machine cannot render MuJoCo.
fn hopper_frame(env: &mut GymEnv) -> Option<Frame> {
    env.reset(Some(0)).unwrap();
    match env.render() {
        Ok(frame) => Some(frame.expect("an env made for rendering renders")),
        Err(e) if no_opengl(&e) => {
            skip::skipped(
                "opengl",
                "the Hopper frame",
                &format!("no OpenGL backend works for MuJoCo: {e}"),
            );
            None
        }
        Err(e) => panic!("{e}"),
    }
}

/// A fixed action sequence for the Hopper's three joints.
fn hopper_actions() -> impl FnMut(&[f64]) -> Action {
    let mut t = 0usize;
    move |_| {
        t += 1;
        Action::Box(
            (0..3)
                .map(|j| ((t * 7 + j * 3) % 11) as f64 / 5.0 - 1.0)
                .collect(),
        )
    }
}

fn decode(path: &Path) -> (u16, u16, usize) {
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options
        .read_info(std::fs::File::open(path).unwrap())
        .unwrap();
    let (w, h) = (decoder.width(), decoder.height());
    let mut n = 0;
    while decoder.read_next_frame().unwrap().is_some() {
        n += 1;
    }
    (w, h, n)
}

#[test]
fn hopper_renders_and_records_a_gif() {
    setup();
    let mut env = GymEnv::make_for_render("Hopper-v5").unwrap();
    let Some(frame) = hopper_frame(&mut env) else {
        return;
    };
    assert_eq!(
        (frame.width, frame.height),
        (480, 480),
        "Gymnasium's MuJoCo default size"
    );
    assert_eq!(frame.rgb.len(), 480 * 480 * 3);
    let first = frame.pixel(0, 0);
    let differing = frame.rgb.chunks_exact(3).filter(|p| *p != first).count();
    assert!(
        differing > 10_000,
        "a near-constant picture: {differing} pixels differ"
    );

    // Critic chose a headless backend, unless the user set one.
    let backend: Option<String> = with_python(|py| {
        py.import("os")
            .and_then(|os| os.getattr("environ"))
            .and_then(|env| env.call_method1("get", ("MUJOCO_GL",)))
            .and_then(|v| v.extract())
            .unwrap()
    });
    println!("MuJoCo rendered with MUJOCO_GL={backend:?}");
    assert!(backend.is_some(), "MUJOCO_GL was not chosen");

    let frames = record_episode(&mut env, 1, 19, hopper_actions()).unwrap();
    assert!(
        frames.len() >= 10 && frames.len() <= 20,
        "{} frames",
        frames.len()
    );
    assert!(
        frames.windows(2).any(|p| p[0] != p[1]),
        "the Hopper never moved"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("hopper.gif");
    write_gif(&path, &frames, 25).unwrap();
    assert_eq!(decode(&path), (480, 480, frames.len()));
}

#[test]
fn make_for_render_by_name_renders_gymnasium_envs() {
    setup();
    let mut env = make_for_render("Hopper").unwrap();
    env.reset(Some(0)).unwrap();
    match env.render() {
        Ok(frame) => assert_eq!(frame.map(|f| (f.width, f.height)), Some((480, 480))),
        Err(e) if no_opengl(&e) => skip::skipped(
            "opengl",
            "make_for_render_by_name_renders_gymnasium_envs",
            &format!("no OpenGL backend works for MuJoCo: {e}"),
        ),
        Err(e) => panic!("{e}"),
    }
    // Native envs come out as `make` gives them, and render.
    let mut cartpole = make_for_render("CartPole-v1").unwrap();
    cartpole.reset(Some(0)).unwrap();
    assert!(cartpole.render().unwrap().is_some());
}

#[test]
fn envs_without_a_render_mode_give_none() {
    setup();
    for id in ["Hopper-v5", "CartPole-v1"] {
        let mut env = GymEnv::make(id).unwrap();
        env.reset(Some(0)).unwrap();
        assert_eq!(env.render().unwrap(), None, "{id}");
    }
    let mut env = make("Hopper").unwrap();
    env.reset(Some(0)).unwrap();
    assert_eq!(env.render().unwrap(), None);
    let err = record_episode(env.as_mut(), 0, 5, hopper_actions()).unwrap_err();
    assert!(err.to_string().contains("cannot render"), "{err}");
}

/// Sizes of typical videos, for the docs: `cargo test --release -p critic-envs --test
/// gymnasium_video -- --ignored --nocapture`.
#[test]
#[ignore = "measures file sizes; run by hand"]
fn measure_gif_sizes() {
    setup();
    let dir = tempfile::tempdir().unwrap();
    let mut cartpole = make("CartPole-v1").unwrap();
    let frames = record_episode(cartpole.as_mut(), 0, 199, |obs| {
        Action::Discrete(usize::from(obs[2] + 0.5 * obs[3] > 0.0))
    })
    .unwrap();
    let path = dir.path().join("cartpole.gif");
    let start = std::time::Instant::now();
    write_gif(&path, &frames, 50).unwrap();
    println!(
        "CartPole: {} frames of 300x200, {} bytes, written in {:?}",
        frames.len(),
        std::fs::metadata(&path).unwrap().len(),
        start.elapsed()
    );
    let mut hopper = GymEnv::make_for_render("Hopper-v5").unwrap();
    let start = std::time::Instant::now();
    let frames = record_episode(&mut hopper, 0, 99, |_| Action::Box(vec![0.0; 3])).unwrap();
    let recorded = start.elapsed();
    let path = dir.path().join("hopper.gif");
    let start = std::time::Instant::now();
    write_gif(&path, &frames, 25).unwrap();
    println!(
        "Hopper: {} frames of 480x480, {} bytes, recorded in {recorded:?}, written in {:?}",
        frames.len(),
        std::fs::metadata(&path).unwrap().len(),
        start.elapsed()
    );
}
