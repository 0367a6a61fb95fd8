//! Shared helpers of the hrl example programs.

use std::process::ExitCode;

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
