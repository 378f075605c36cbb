//! Videos of episodes: record the frames of an episode ([`record_episode`]) and write them as
//! an animated GIF ([`write_gif`]).
//!
//! ```no_run
//! use critic_envs::{Action, make, video};
//!
//! let mut env = make("CartPole-v1")?;
//! let frames = video::record_episode(env.as_mut(), 0, 500, |obs| {
//!     Action::Discrete(usize::from(obs[2] > 0.0))
//! })?;
//! // CartPole runs at 50 steps a second; keep every second frame, played at 25 fps.
//! video::write_gif("cartpole.gif".as_ref(), &video::every_nth(&frames, 2), 25)?;
//! # Ok::<(), critic_envs::EnvError>(())
//! ```

use std::path::Path;

use crate::{Action, Env, EnvError, Frame};

/// NeuQuant's speed for frames with more than 256 colours (1 is best and slowest, 30 fastest).
const QUANTIZE_SPEED: i32 = 10;

/// Every `n`-th frame of `frames`, the first one included (`n = 1` keeps them all), to make a
/// video shorter or smaller: [`write_gif`] writes every frame it is given.
///
/// # Panics
/// If `n` is 0.
pub fn every_nth(frames: &[Frame], n: usize) -> Vec<Frame> {
    assert!(n > 0, "every_nth needs n > 0");
    frames.iter().step_by(n).cloned().collect()
}

/// Writes `frames` to `path` as an animated GIF that loops forever, showing `fps` frames a
/// second. Every frame given is written (use [`every_nth`] to skip some).
///
/// - Only `.gif` paths are accepted (any other extension is an error: no video encoder
///   ships without a system install).
/// - GIF delays are whole hundredths of a second, and most viewers play delays under 2/100 s
///   slowly, so the delay is `round(100 / fps)` hundredths, at least 2: 50 fps at most.
/// - Frames with at most 256 colours (the native envs' pictures) keep their exact colours;
///   others are reduced to 256 colours per frame with NeuQuant. Each frame after the first
///   stores only the rectangle that changed since the frame before, so a mostly still picture
///   costs little.
/// - The file is written atomically (a temporary file, then a rename), so a crash never
///   leaves a half-written GIF where a good one was.
///
/// Errors: [`EnvError::Io`] for no frames, frames of different or zero sizes, a frame whose
/// `rgb` does not hold `3 * width * height` bytes, a side over 65535 pixels, `fps = 0`, another
/// extension, or a failed write.
pub fn write_gif(path: &Path, frames: &[Frame], fps: u32) -> Result<(), EnvError> {
    check_gif_path(path)?;
    let io = |message: String| EnvError::Io(format!("writing GIF {}: {message}", path.display()));
    let bytes = encode_gif(frames, fps).map_err(io)?;
    crate::write_atomically(path, &bytes).map_err(|e| io(e.to_string()))
}

/// Checks that [`write_gif`] may write `path`, before anything is rendered: it must end in
/// `.gif`, and a file already there must be a GIF (which is replaced); any other file is left
/// alone, with an error.
pub fn check_gif_path(path: &Path) -> Result<(), EnvError> {
    let io = |message: String| EnvError::Io(format!("writing GIF {}: {message}", path.display()));
    let extension = path
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    if extension != "gif" {
        return Err(io(format!(
            "only .gif is supported (got {}); no MP4 encoder is available without a system \
             install: write a .gif, or convert it afterwards (`ffmpeg -i video.gif video.mp4`)",
            if extension.is_empty() {
                "no extension".to_string()
            } else {
                format!(".{extension}")
            }
        )));
    }
    if let Ok(mut file) = std::fs::File::open(path) {
        use std::io::Read;
        let mut magic = [0u8; 4];
        if file.read_exact(&mut magic).is_err() || &magic != b"GIF8" {
            return Err(io(
                "a file that is not a GIF is already there; not replacing it (give another \
                 path, or remove the file)"
                    .into(),
            ));
        }
    }
    Ok(())
}

/// The bytes of the GIF [`write_gif`] writes.
pub fn encode_gif(frames: &[Frame], fps: u32) -> Result<Vec<u8>, String> {
    let first = frames.first().ok_or("no frames to write")?;
    if fps == 0 {
        return Err("fps must be at least 1".into());
    }
    let (width, height) = (first.width, first.height);
    let side = |v: u32| u16::try_from(v).ok().filter(|&v| v > 0);
    let (Some(w16), Some(h16)) = (side(width), side(height)) else {
        return Err(format!(
            "frames of {width}x{height} pixels; GIF sides must be 1 to 65535 pixels"
        ));
    };
    for (i, frame) in frames.iter().enumerate() {
        if (frame.width, frame.height) != (width, height) {
            return Err(format!(
                "frame {i} is {}x{} pixels, frame 0 {width}x{height}; all frames need one size",
                frame.width, frame.height
            ));
        }
        let expected = 3 * width as usize * height as usize;
        if frame.rgb.len() != expected {
            return Err(format!(
                "frame {i} holds {} bytes of RGB, not {expected} (3 * {width} * {height})",
                frame.rgb.len()
            ));
        }
    }
    let delay = ((100.0 / f64::from(fps)).round() as u16).max(2);

    let mut out = Vec::new();
    {
        let fail = |e: gif::EncodingError| e.to_string();
        let mut encoder = gif::Encoder::new(&mut out, w16, h16, &[]).map_err(fail)?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(fail)?;
        let mut previous: Option<&Frame> = None;
        for frame in frames {
            let (left, top, w, h) = match previous {
                None => (0, 0, width, height),
                Some(prev) => changed_rect(prev, frame).unwrap_or((0, 0, 1, 1)),
            };
            let mut rgb = Vec::with_capacity(3 * w as usize * h as usize);
            for y in top..top + h {
                let start = 3 * (y as usize * width as usize + left as usize);
                rgb.extend_from_slice(&frame.rgb[start..start + 3 * w as usize]);
            }
            let mut gif_frame =
                gif::Frame::from_rgb_speed(w as u16, h as u16, &rgb, QUANTIZE_SPEED);
            gif_frame.left = left as u16;
            gif_frame.top = top as u16;
            gif_frame.delay = delay;
            gif_frame.dispose = gif::DisposalMethod::Keep;
            encoder.write_frame(&gif_frame).map_err(fail)?;
            previous = Some(frame);
        }
    }
    Ok(out)
}

/// The smallest rectangle `(left, top, width, height)` holding every pixel where `b` differs
/// from `a` (same size), or `None` if they are equal.
fn changed_rect(a: &Frame, b: &Frame) -> Option<(u32, u32, u32, u32)> {
    let width = a.width as usize;
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (y, (row_a, row_b)) in a
        .rgb
        .chunks_exact(3 * width)
        .zip(b.rgb.chunks_exact(3 * width))
        .enumerate()
    {
        if row_a == row_b {
            continue;
        }
        let differs = |x: &usize| row_a[3 * x..3 * x + 3] != row_b[3 * x..3 * x + 3];
        let first = (0..width).find(differs)?;
        let last = (0..width).rev().find(differs)?;
        x0 = x0.min(first);
        x1 = x1.max(last);
        y0 = y0.min(y);
        y1 = y;
    }
    (x0 != usize::MAX).then(|| {
        (
            x0 as u32,
            y0 as u32,
            (x1 - x0 + 1) as u32,
            (y1 - y0 + 1) as u32,
        )
    })
}

/// Plays one episode of `env` and returns its frames: resets with `seed`, renders the first
/// frame, then steps with `act(observation)` until the episode ends (terminated or truncated)
/// or `max_steps` steps were taken, rendering after each step. So an episode of `n` steps gives
/// `n + 1` frames.
///
/// Errors if the env cannot render ([`Env::render`] returns `None`), with a message that says
/// which envs can, and with any error of the env's reset, step or render.
pub fn record_episode(
    env: &mut dyn Env,
    seed: u64,
    max_steps: usize,
    act: impl FnMut(&[f64]) -> Action,
) -> Result<Vec<Frame>, EnvError> {
    record_episode_every(env, seed, max_steps, 1, act)
}

/// [`record_episode`], rendering only after every `every`-th step (and the first frame, and
/// the last step of the episode): for envs whose render is slow (MuJoCo without a GPU), this
/// skips the work instead of dropping frames afterwards.
///
/// # Panics
/// If `every` is 0.
pub fn record_episode_every(
    env: &mut dyn Env,
    seed: u64,
    max_steps: usize,
    every: usize,
    mut act: impl FnMut(&[f64]) -> Action,
) -> Result<Vec<Frame>, EnvError> {
    assert!(every > 0, "record_episode_every needs every >= 1");
    let mut obs = env.reset(Some(seed))?.obs;
    let mut frames = vec![render_or_explain(env)?];
    for t in 1..=max_steps {
        let step = env.step(&act(&obs))?;
        let last = step.done() || t == max_steps;
        if t % every == 0 || last {
            frames.push(render_or_explain(env)?);
        }
        if step.done() {
            break;
        }
        obs = step.obs;
    }
    Ok(frames)
}

fn render_or_explain(env: &mut dyn Env) -> Result<Frame, EnvError> {
    env.render()?.ok_or_else(|| EnvError::Other {
        env: env.id().to_string(),
        message: format!(
            "env `{}` cannot render; videos work for CartPole-v1, Pendulum-v1 and Gymnasium \
             envs with rgb_array rendering (made by `make_for_render`)",
            env.id()
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solid(width: u32, height: u32, rgb: [u8; 3]) -> Frame {
        Frame {
            width,
            height,
            rgb: rgb.repeat((width * height) as usize),
        }
    }

    #[test]
    fn changed_rect_bounds_the_changes() {
        let a = solid(5, 4, [1, 2, 3]);
        assert_eq!(changed_rect(&a, &a), None);
        let mut b = a.clone();
        for (x, y) in [(1, 1), (3, 2)] {
            b.rgb[3 * (y * 5 + x)] = 9;
        }
        assert_eq!(changed_rect(&a, &b), Some((1, 1, 3, 2)));
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(encode_gif(&[], 10).unwrap_err().contains("no frames"));
        let f = solid(3, 2, [0, 0, 0]);
        assert!(encode_gif(std::slice::from_ref(&f), 0).is_err());
        let g = solid(2, 3, [0, 0, 0]);
        assert!(
            encode_gif(&[f.clone(), g], 10)
                .unwrap_err()
                .contains("one size")
        );
        let mut short = f.clone();
        short.rgb.pop();
        assert!(encode_gif(&[f, short], 10).unwrap_err().contains("bytes"));
        assert!(encode_gif(&[solid(0, 0, [0, 0, 0])], 10).is_err());
    }

    #[test]
    fn every_nth_keeps_the_first() {
        let frames: Vec<Frame> = (0..5).map(|i| solid(1, 1, [i, 0, 0])).collect();
        let kept: Vec<u8> = every_nth(&frames, 2).iter().map(|f| f.rgb[0]).collect();
        assert_eq!(kept, vec![0, 2, 4]);
        assert_eq!(every_nth(&frames, 1).len(), 5);
    }
}
