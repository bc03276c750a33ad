//! The `odoins` command-line tool; everything lives in [`odoins::cli`].

use std::process::ExitCode;

fn main() -> ExitCode {
    let code = odoins::cli::run(
        std::env::args_os(),
        &mut std::io::stdout(),
        &mut std::io::stderr(),
    );
    ExitCode::from(code)
}
