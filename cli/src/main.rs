//! The `critic` binary: see [`critic_cli::main`].

fn main() -> anyhow::Result<()> {
    critic_cli::main()
}
