//! Build the report of a results directory: `cargo run -p coordinator --example report -- DIR`.
//! The same as `coordinator report DIR`, for use before that subcommand is wired.

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let Some(dir) = std::env::args_os().nth(1).map(PathBuf::from) else {
        eprintln!("usage: report DIR");
        return ExitCode::from(2);
    };
    match coordinator::report::build(&dir) {
        Ok(report) => {
            println!("{}", report.index.display());
            println!("{}", report.verdict);
            for m in &report.missing {
                println!("missing: {m}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
