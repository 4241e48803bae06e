//! The `weldsight` command line: parses arguments ([`cli`]), calls into the
//! crates ([`run`]).
//! Exit status: 0 success, 1 some capture failed, 2 bad usage.

mod cli;
mod run;

use std::process::ExitCode;

use clap::Parser;
use infer::cli::CliError;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match run::run(args) {
        Ok(code) => code,
        Err(e) => {
            // A closed pipe (`weldsight … | head`) is a normal end.
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) {
                return ExitCode::SUCCESS;
            }
            let mut msg = e.to_string();
            for cause in e.chain().skip(1) {
                let c = cause.to_string();
                if !msg.contains(&c) {
                    msg.push_str(": ");
                    msg.push_str(&c);
                }
            }
            eprintln!("error: {msg}");
            if e.downcast_ref::<CliError>().is_some_and(CliError::is_usage) {
                ExitCode::from(run::EXIT_USAGE)
            } else {
                ExitCode::from(run::EXIT_FAILED)
            }
        }
    }
}
