//! The `vislink` binary: see `vislink-cli`.

fn main() -> std::process::ExitCode {
    vislink_cli::main()
}
