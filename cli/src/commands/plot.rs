//! `critic plot DIR...`: the paper's figures and `summary.md` from sweep or run folders.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Parser;

/// Draw the paper's figures (PNG and SVG) and summary.md from sweep folders or run folders:
/// mean +- std over seeds, one line per setting, one panel per env.
#[derive(Parser, Debug)]
#[command(name = "critic plot")]
pub struct PlotArgs {
    /// Sweep folders, run folders, or folders holding run folders.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Where to write the figures and summary.md (default: DIR/plots for one DIR).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Env-step counts the summary also reports the evaluation return at (the first evaluation
    /// at or after each), where a run reached them.
    #[arg(long, value_delimiter = ',', default_values_t = [1_000_000u64, 5_000_000])]
    at: Vec<u64>,
}

pub fn main(args: impl IntoIterator<Item = std::ffi::OsString>) -> Result<()> {
    let args =
        PlotArgs::parse_from(std::iter::once(std::ffi::OsString::from("critic plot")).chain(args));
    let out = match (&args.out, args.dirs.as_slice()) {
        (Some(out), _) => out.clone(),
        (None, [dir]) => dir.join("plots"),
        (None, _) => bail!("with several folders, say where the figures go: --out DIR"),
    };
    draw(&args.dirs, &out, &args.at)
}

/// The finished runs of `runs`, saying which were left out (running, stopped, failed: a sweep
/// whose tasks still run); all of them, saying so, when none has finished.
fn only_finished(runs: Vec<critic::results::RunData>) -> Vec<critic::results::RunData> {
    let finished = |r: &critic::results::RunData| {
        critic::run::read_status(&r.dir).is_none_or(|s| s.state == critic::run::RunState::Finished)
    };
    if !runs.iter().any(finished) {
        eprintln!(
            "note: none of the {} runs has finished; plotting each as far as it has come",
            runs.len()
        );
        return runs;
    }
    let (done, left): (Vec<_>, Vec<_>) = runs.into_iter().partition(finished);
    if !left.is_empty() {
        let names: Vec<String> = left.iter().map(|r| r.dir.display().to_string()).collect();
        eprintln!(
            "plotting the {} finished runs; left out {} that have not finished (yet): {}",
            done.len(),
            left.len(),
            names.join(", ")
        );
    }
    done
}

/// Reads the runs under `dirs` and writes the figures and summary into `out`, saying what it
/// wrote.
pub fn draw(dirs: &[PathBuf], out: &std::path::Path, at: &[u64]) -> Result<()> {
    let runs = only_finished(critic::results::collect_runs(dirs)?);
    for run in &runs {
        let damaged = run.damaged_rows();
        if !damaged.is_empty() {
            let rows: Vec<String> = damaged.iter().map(usize::to_string).collect();
            eprintln!(
                "warning: {}: progress.csv rows {} do not have the header's number of fields \
                 (cut short or torn); they are left out of the figures",
                run.dir.display(),
                rows.join(", ")
            );
        }
    }
    let groups = critic::results::group_runs(&runs);
    let written = critic::results::write_report(&runs, out, at)?;
    let envs = critic::results::envs_of(&groups);
    println!(
        "plotted {} runs ({} settings on {} envs) into {}: {} figures (PNG and SVG) and summary.md",
        runs.len(),
        groups.len(),
        envs.len(),
        out.display(),
        (written.len() - 1) / 2
    );
    Ok(())
}
