//! `trri`: see `trri --help` and README.md.

use std::process::ExitCode;

fn main() -> ExitCode {
    match trri::cli::run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
