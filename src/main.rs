//! `trri`: see `trri --help` and README.md.

use std::process::ExitCode;

fn main() -> ExitCode {
    // Before any thread allocates (see the function for why).
    trri::allocator::keep_freed_memory();
    // A panic is a bug, but it still must not break the exit-code contract
    // (0 ok, 1 some runs failed, 2 stopped): report it and exit 2.
    match std::panic::catch_unwind(trri::cli::run) {
        Ok(Ok(code)) => code,
        // The reader of our output went away (`| head`): nothing more to say.
        Ok(Err(e)) if trri::cli::is_broken_pipe(&e) => ExitCode::SUCCESS,
        // SIGINT/SIGTERM: the job cleaned up on its way out.
        Ok(Err(e)) if trri::cli::interrupted(&e).is_some() => {
            let stop = trri::cli::interrupted(&e).expect("found above");
            trri::diagln!("trri: {stop}");
            ExitCode::from(stop.exit_code())
        }
        Ok(Err(e)) => {
            // Messages echo input values (run ids, column names, file text): no control character gets through.
            trri::diagln!("error: {}", trri::io::printable_message(&format!("{e:#}")));
            ExitCode::from(2)
        }
        Err(_) => {
            // The panic hook printed where (trri::io::plumbing::guard keeps it quiet only inside decoders).
            trri::diagln!("error: internal error (a bug in trri, please report it with the command line and the message above); no result was written");
            ExitCode::from(2)
        }
    }
}
