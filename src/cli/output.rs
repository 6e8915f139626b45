//! Console output: stdout that reports its errors instead of panicking, one progress
//! helper, and the mapping of a command's result to the exit status and the message on
//! stderr.

use std::io::{self, IsTerminal, Write};
use std::process::ExitCode;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Standard output, buffered. A write error (a closed pipe, a full disk) is returned to
/// the command, which stops; [`exit`] turns it into the exit status.
pub struct Out {
    inner: io::BufWriter<io::Stdout>,
}

impl Out {
    /// The process's standard output.
    pub fn stdout() -> Self {
        Self {
            inner: io::BufWriter::new(io::stdout()),
        }
    }
}

impl Write for Out {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.inner.write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

/// The one progress bar of every command, on stderr (hidden when stderr is not a
/// terminal); cleared when dropped.
pub struct Progress {
    bar: ProgressBar,
}

impl Progress {
    /// A bar over a run's phases: a message and the fraction done.
    pub fn phases() -> Self {
        Self::new(
            1000,
            "{spinner} {msg:<26} [{bar:30}] {percent:>3}% {elapsed}",
        )
    }

    /// A bar over `n` runs (`sweep`).
    pub fn runs(n: u64) -> Self {
        Self::new(
            n,
            "{spinner} sweep [{bar:30}] {pos}/{len} runs {per_sec} {elapsed} (eta {eta})",
        )
    }

    fn new(len: u64, template: &str) -> Self {
        let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
        bar.set_style(ProgressStyle::with_template(template).expect("a valid template"));
        Self { bar }
    }

    /// Show phase `what` at fraction `frac` (0..1) of the work.
    pub fn phase(&self, what: &str, frac: f64) {
        self.bar.set_message(what.to_owned());
        self.bar
            .set_position((frac.clamp(0.0, 1.0) * 1000.0) as u64);
    }

    /// One run done.
    pub fn tick(&self) {
        self.bar.inc(1);
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

/// A command's result as the exit status, with its error on stderr: a broken pipe
/// quietly (141, as a shell reports SIGPIPE), a scenario, rig or log error with its
/// source line and a caret, anything else as the chain of its causes (2).
pub fn exit(result: anyhow::Result<ExitCode>) -> ExitCode {
    let e = match result {
        Ok(code) => return code,
        Err(e) => e,
    };
    if is_broken_pipe(&e) {
        return ExitCode::from(141);
    }
    print_error(&e);
    ExitCode::from(2)
}

/// True when the reader of the output went away.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<io::Error>()
            .is_some_and(|io| io.kind() == io::ErrorKind::BrokenPipe)
    })
}

/// An error on stderr, located and coloured as every command prints it.
pub fn print_error(e: &anyhow::Error) {
    let color = io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none();
    let _ = writeln!(io::stderr(), "{}", flexsense::diagnostics::render(e, color));
}
