//! The `ulag` binary: parses the command line and dispatches to [`cli`].

mod cli;

fn main() {
    if let Err(e) = cli::run() {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
