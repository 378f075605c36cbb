//! A `critic` command that knows an env of your own: register it, then hand over to
//! `critic_cli::main()`. Everything the command does works with it: training, `--resume`,
//! `--evaluate`, and `sweep` (whose runs are this binary again, so they know the env too).
//!
//! `cargo run --release --example custom_cli -- --env Reach-v0 --total-steps 20480`
//! `cargo run --release --example custom_cli -- sweep --envs Reach-v0 --algos vpg:50,ppo --seeds 1-3 --total-steps 20480`

#[path = "../../examples/shared/reach_env.rs"]
mod reach_env;

fn main() -> anyhow::Result<()> {
    reach_env::Reach::register()?;
    critic_cli::main()
}
