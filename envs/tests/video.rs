//! Videos of the native envs: CartPole and Pendulum episodes recorded with `record_episode`,
//! written with `write_gif` and decoded again; the CartPole picture shows the pole where the
//! state says; envs that cannot render say so.

use std::path::Path;

use critic_envs::classic::{
    Acrobot, CARTPOLE_POLE_COLOR, CARTPOLE_RENDER_SIZE, CartPole, PENDULUM_RENDER_SIZE, Pendulum,
};
use critic_envs::video::{every_nth, record_episode, write_gif};
use critic_envs::{Action, Env, EnvError, Frame, make};

/// A decoded GIF: the logical screen size and each frame composited onto the screen as RGB.
struct Decoded {
    width: u32,
    height: u32,
    frames: Vec<Vec<u8>>,
    delays: Vec<u16>,
}

fn decode_gif(path: &Path) -> Decoded {
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options
        .read_info(std::fs::File::open(path).unwrap())
        .unwrap();
    let (width, height) = (u32::from(decoder.width()), u32::from(decoder.height()));
    let mut screen = vec![0u8; 3 * (width * height) as usize];
    let (mut frames, mut delays) = (Vec::new(), Vec::new());
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        // Composite the sub-rectangle (all our frames keep what lies under them).
        for y in 0..usize::from(frame.height) {
            for x in 0..usize::from(frame.width) {
                let src = 4 * (y * usize::from(frame.width) + x);
                if frame.buffer[src + 3] == 0 {
                    continue;
                }
                let (sx, sy) = (x + usize::from(frame.left), y + usize::from(frame.top));
                let dst = 3 * (sy * width as usize + sx);
                screen[dst..dst + 3].copy_from_slice(&frame.buffer[src..src + 3]);
            }
        }
        frames.push(screen.clone());
        delays.push(frame.delay);
    }
    Decoded {
        width,
        height,
        frames,
        delays,
    }
}

/// Records an episode of `steps` steps with seed 3, writes it, decodes it, and checks the GIF
/// against the frames; returns the frames.
fn check_video(
    env: &mut dyn Env,
    act: impl FnMut(&[f64]) -> Action,
    steps: usize,
    size: (u32, u32),
) -> Vec<Frame> {
    let frames = record_episode(env, 3, steps, act).unwrap();
    assert_eq!(
        frames.len(),
        steps + 1,
        "one frame per step, plus the first"
    );
    for f in &frames {
        assert_eq!((f.width, f.height), size);
        assert_eq!(f.rgb.len(), 3 * (size.0 * size.1) as usize);
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("episode.gif");
    write_gif(&path, &frames, 25).unwrap();
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, ["episode.gif"], "a temporary file was left behind");
    let gif = decode_gif(&path);
    assert_eq!((gif.width, gif.height), size);
    assert_eq!(gif.frames.len(), frames.len());
    assert!(
        gif.delays.iter().all(|&d| d == 4),
        "25 fps is 4/100 s a frame"
    );
    // The native pictures have few colours, so the GIF keeps them exactly.
    for (i, (decoded, frame)) in gif.frames.iter().zip(&frames).enumerate() {
        assert!(
            decoded == &frame.rgb,
            "frame {i} differs after the GIF round trip"
        );
    }
    let still: Vec<usize> = (1..gif.frames.len())
        .filter(|&i| gif.frames[i] == gif.frames[i - 1])
        .collect();
    assert!(
        still.is_empty(),
        "frames {still:?} equal the frame before: nothing moved"
    );
    frames
}

/// A CartPole policy that keeps the pole up for a while (push the way the pole falls) while
/// the cart drifts right, so that something moves in every frame.
fn cartpole_policy() -> impl FnMut(&[f64]) -> Action {
    |obs| Action::Discrete(usize::from(obs[2] + 0.5 * obs[3] > -0.04))
}

#[test]
fn cartpole_episode_to_gif() {
    let mut env = make("CartPole-v1").unwrap();
    let frames = check_video(env.as_mut(), cartpole_policy(), 40, CARTPOLE_RENDER_SIZE);
    // Deterministic pixels: the same seed and actions give the same video.
    let again = record_episode(env.as_mut(), 3, 40, cartpole_policy()).unwrap();
    assert!(again == frames, "the same episode rendered differently");
}

#[test]
fn pendulum_episode_to_gif() {
    let mut env = make("Pendulum-v1").unwrap();
    let frames = check_video(
        env.as_mut(),
        |obs| Action::Box(vec![if obs[2] > 0.0 { 2.0 } else { -2.0 }]),
        30,
        PENDULUM_RENDER_SIZE,
    );
    // Every frame shows the red rod and the black axle.
    for f in &frames {
        let red = f
            .rgb
            .chunks_exact(3)
            .filter(|p| *p == [204, 77, 77])
            .count();
        assert!(red > 200, "{red} rod pixels");
        let (w, h) = PENDULUM_RENDER_SIZE;
        assert_eq!(
            f.pixel(w / 2, h / 2),
            [0, 0, 0],
            "the axle is at the centre"
        );
    }
}

#[test]
fn record_episode_stops_at_the_episode_end() {
    // Always pushing right topples the pole within a few dozen steps.
    let mut env = make("CartPole-v1").unwrap();
    let frames = record_episode(env.as_mut(), 0, 500, |_| Action::Discrete(1)).unwrap();
    assert!(
        frames.len() > 5 && frames.len() < 100,
        "{} frames",
        frames.len()
    );
    // And the step cap holds.
    let frames = record_episode(env.as_mut(), 0, 3, |_| Action::Discrete(1)).unwrap();
    assert_eq!(frames.len(), 4);
}

/// Pixels of the pole's colour left and right of the cart's centre line (those centred on it
/// count for neither).
fn pole_pixels_left_right(frame: &Frame, cart_column: f64) -> (usize, usize) {
    let (mut left, mut right) = (0, 0);
    for y in 0..frame.height {
        for x in 0..frame.width {
            let centre = x as f64 + 0.5;
            if frame.pixel(x, y) == CARTPOLE_POLE_COLOR && centre != cart_column {
                if centre < cart_column {
                    left += 1;
                } else {
                    right += 1;
                }
            }
        }
    }
    (left, right)
}

#[test]
fn cartpole_pole_leans_where_the_state_says() {
    let mut env = CartPole::new();
    let (w, _) = CARTPOLE_RENDER_SIZE;
    // Cart at x = 1 (right of centre), pole tilted right by 0.3 rad, then left.
    let scale = w as f64 / 4.8;
    let cart_column = 1.0 * scale + w as f64 / 2.0;
    env.set_state(&[1.0, 0.0, 0.3, 0.0]);
    let (left, right) = pole_pixels_left_right(&env.render().unwrap().unwrap(), cart_column);
    assert!(
        right > 3 * left && right > 100,
        "tilted right: {left} left, {right} right"
    );
    env.set_state(&[1.0, 0.0, -0.3, 0.0]);
    let (left, right) = pole_pixels_left_right(&env.render().unwrap().unwrap(), cart_column);
    assert!(
        left > 3 * right && left > 100,
        "tilted left: {left} left, {right} right"
    );
    // Upright: balanced, and the pole's top is above the cart.
    env.set_state(&[1.0, 0.0, 0.0, 0.0]);
    let frame = env.render().unwrap().unwrap();
    let (left, right) = pole_pixels_left_right(&frame, cart_column);
    assert_eq!(left, right, "upright");
    assert!(left > 50, "upright: {left} pole pixels each side");
    // The cart is black at its centre, at Gymnasium's height (100 of 400 from the bottom).
    let (_, h) = CARTPOLE_RENDER_SIZE;
    assert_eq!(
        frame.pixel(cart_column as u32 + 5, h - h / 4 - 3),
        [0, 0, 0]
    );
    // Rendering does not move the env.
    assert_eq!(env.state(), vec![1.0, 0.0, 0.0, 0.0]);
}

#[test]
fn pendulum_rod_points_where_the_state_says() {
    let mut env = Pendulum::new();
    let (w, h) = PENDULUM_RENDER_SIZE;
    let red = [204, 77, 77];
    let count = |f: &Frame, keep: &dyn Fn(u32, u32) -> bool| {
        (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| keep(x, y) && f.pixel(x, y) == red)
            .count()
    };
    // theta = 0 points up (top half of the image), theta = pi down.
    env.set_state(&[0.0, 0.0]);
    let up = env.render().unwrap().unwrap();
    assert!(count(&up, &|_, y| y < h / 2 - 10) > 200);
    assert_eq!(count(&up, &|_, y| y > h / 2 + 10), 0);
    env.set_state(&[std::f64::consts::PI, 0.0]);
    let down = env.render().unwrap().unwrap();
    assert_eq!(count(&down, &|_, y| y < h / 2 - 10), 0);
    // theta = pi/2 turns counter-clockwise: the rod points left.
    env.set_state(&[std::f64::consts::FRAC_PI_2, 0.0]);
    let left = env.render().unwrap().unwrap();
    assert!(count(&left, &|x, _| x < w / 2 - 10) > 200);
    assert_eq!(count(&left, &|x, _| x > w / 2 + 10), 0);
}

#[test]
fn envs_that_cannot_render_say_so() {
    let mut acrobot = Acrobot::new();
    assert_eq!(acrobot.render().unwrap(), None);
    let mut wrapped = make("MountainCarContinuous-v0").unwrap();
    assert_eq!(wrapped.render().unwrap(), None);
    let err = record_episode(wrapped.as_mut(), 0, 10, |_| Action::Box(vec![0.0])).unwrap_err();
    let message = err.to_string();
    assert!(
        message.contains("cannot render") && message.contains("CartPole-v1"),
        "{message}"
    );
}

#[test]
fn write_gif_refuses_other_formats_and_keeps_old_files() {
    let mut env = CartPole::new();
    env.reset(Some(0)).unwrap();
    let frame = env.render().unwrap().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mp4 = dir.path().join("video.mp4");
    let err = write_gif(&mp4, std::slice::from_ref(&frame), 30).unwrap_err();
    assert!(matches!(err, EnvError::Io(_)));
    assert!(err.to_string().contains("only .gif is supported"), "{err}");
    assert!(!mp4.exists());
    // A failed write (frames of two sizes) leaves the good GIF that was there.
    let path = dir.path().join("video.GIF");
    write_gif(&path, std::slice::from_ref(&frame), 30).unwrap();
    let good = std::fs::read(&path).unwrap();
    let small = Frame {
        width: 1,
        height: 1,
        rgb: vec![0, 0, 0],
    };
    assert!(write_gif(&path, &[frame.clone(), small], 30).is_err());
    assert_eq!(std::fs::read(&path).unwrap(), good);
    // A folder that does not exist is an error, not a panic.
    assert!(write_gif(&dir.path().join("no/such.gif"), &[frame], 30).is_err());
}

#[test]
fn every_nth_shortens_a_video() {
    let mut env = make("CartPole-v1").unwrap();
    let frames = record_episode(env.as_mut(), 1, 20, cartpole_policy()).unwrap();
    let kept = every_nth(&frames, 3);
    assert_eq!(kept.len(), frames.len().div_ceil(3));
    assert!(kept[1] == frames[3]);
}
