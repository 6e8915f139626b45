//! `flexsense`: run scenario files, check their bounds, validate them, run the estimators
//! on a rig's logs. The command-line layer (clap definitions, console output, progress
//! bars, recording sinks) is in `src/cli/`; everything it calls is the `flexsense`
//! library, which returns values and prints nothing.
//!
//! Exit status: 0 success; 1 a bound failed (`check`); 2 a usage, scenario or output
//! error; 141 the reader of the output went away (a broken pipe, as `head` does).

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = match cli::Cli::try_parse() {
        Ok(a) => a,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    if let Some(bytes) = args.memory_limit {
        flexsense::limits::set_memory_limit(bytes);
    }
    cli::exit(args.command.run())
}
