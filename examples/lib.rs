//! Shared helpers of the hrl example programs, and the domain code of the tutorials: the
//! new-domain tutorial's [`coverage`] and the moving-obstacle tutorial's [`pads`].

use std::process::ExitCode;

#[path = "src/coverage.rs"]
pub mod coverage;
#[path = "src/experiment.rs"]
pub mod experiment;
#[path = "src/pads.rs"]
pub mod pads;
#[path = "src/reproduce.rs"]
pub mod reproduce;
#[path = "src/training.rs"]
pub mod training;
#[path = "src/tutorial_world.rs"]
mod tutorial_world;

/// Ends a program: success, or the error as one line on stderr (`error: ...`) and a failure
/// exit code — never a backtrace.
pub fn finish(result: Result<(), String>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
