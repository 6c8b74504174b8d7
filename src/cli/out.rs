//! Standard output of every command. `println!` panics when stdout fails (`| head -1`, a full
//! disk); the CLI's `println!`/`print!` (macros in `cli/mod.rs`) come here instead: a closed
//! pipe ends the process quietly with exit 0 (as ripgrep does), any other write error is one
//! `error:` line and exit 2. Output files are complete before anything is printed, so exiting
//! here never leaves a half-written file.

use std::io::Write;

/// Write `args` (and a newline when `newline`) to stdout, or end the process as above.
pub fn write(args: std::fmt::Arguments<'_>, newline: bool) {
    let mut out = std::io::stdout().lock();
    let r = out
        .write_fmt(args)
        .and_then(|()| {
            if newline {
                out.write_all(b"\n")
            } else {
                Ok(())
            }
        })
        .and_then(|()| out.flush());
    if let Err(e) = r {
        fail(&e);
    }
}

/// Flush stdout at the end of a command (same rules).
pub fn finish() {
    if let Err(e) = std::io::stdout().lock().flush() {
        fail(&e);
    }
}

fn fail(e: &std::io::Error) -> ! {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(0);
    }
    eprintln!("error: writing to standard output: {e}");
    std::process::exit(2);
}

/// Safety net for output written with std's `println!` outside the CLI's modules: its panic
/// ("failed printing to stdout") gets the same treatment instead of a panic message and 101.
pub fn install_panic_hook() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let msg = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| info.payload().downcast_ref::<&str>().copied())
            .unwrap_or("");
        if let Some(rest) = msg.strip_prefix("failed printing to stdout: ") {
            if rest.contains("Broken pipe") || rest.contains("os error 32") {
                std::process::exit(0);
            }
            eprintln!("error: writing to standard output: {rest}");
            std::process::exit(2);
        }
        default(info);
    }));
}
