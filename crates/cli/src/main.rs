//! The `vislink` binary: see `vislink-cli`.

fn main() {
    std::process::exit(vislink_cli::main());
}
