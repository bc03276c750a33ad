//! Progress on stderr while a command reads and passes over a drive.

use super::*;

/// A spinner on stderr for work that may take more than a second (hidden with `--quiet`
/// and, by indicatif, when stderr is not a terminal).
pub(super) fn spinner(quiet: bool, msg: &'static str) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new_spinner().with_message(msg);
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    bar
}

/// The names of the pipeline's passes over the drive, in order (the progress
/// bar's stages): a levelling pass for a given heading, the observability pass,
/// the pre-calibration, the coarse alignment (self-contained start only), the EKF.
pub(super) fn pipeline_passes(levelled: bool, self_contained: bool) -> Vec<&'static str> {
    let mut v = Vec::new();
    if levelled {
        v.push("level");
    }
    v.extend(["observe", "calibrate"]);
    if self_contained {
        v.push("coarse");
    }
    v.push("EKF");
    v
}

/// The progress of the passes over a drive on stderr: the pass by name, its
/// percentage and the time left. Drawn only when stderr is a terminal and
/// `--quiet` is not given.
pub(super) struct Progress {
    pub(super) bar: indicatif::ProgressBar,
    passes: Vec<&'static str>,
    next: std::cell::Cell<usize>,
}

impl Progress {
    pub(super) fn new(quiet: bool, passes: &[&'static str]) -> Self {
        use std::io::IsTerminal as _;
        let bar = if quiet || !std::io::stderr().is_terminal() {
            indicatif::ProgressBar::hidden()
        } else {
            indicatif::ProgressBar::with_draw_target(
                None,
                indicatif::ProgressDrawTarget::stderr_with_hz(8),
            )
        };
        Self {
            bar,
            passes: passes.to_vec(),
            next: std::cell::Cell::new(0),
        }
    }

    /// A stage without a known length (reading the files, simulating): a spinner.
    pub(super) fn stage(&self, name: &str) {
        self.bar.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {prefix:>14} {elapsed:>4} {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
        );
        self.bar.set_prefix(name.to_owned());
        self.bar
            .enable_steady_tick(std::time::Duration::from_millis(120));
    }

    /// The next pass, over `len` samples.
    pub(super) fn pass(&self, len: u64) {
        let i = self.next.get();
        self.next.set(i + 1);
        let name = self.passes.get(i).copied().unwrap_or("pass");
        self.bar.disable_steady_tick();
        self.bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix:>14} [{bar:32}] {percent:>3}% ETA {eta:>4}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        self.bar
            .set_prefix(format!("{}/{} {name}", i + 1, self.passes.len().max(i + 1)));
        self.bar.reset();
        self.bar.set_length(len);
    }

    pub(super) fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// A drive whose passes move a [`Progress`].
pub(super) struct Watched<'a> {
    inner: &'a dyn DriveSource<PipelineError>,
    progress: &'a Progress,
}

impl<'a> Watched<'a> {
    pub(super) fn new(inner: &'a dyn DriveSource<PipelineError>, progress: &'a Progress) -> Self {
        Self { inner, progress }
    }
}

impl DriveSource<PipelineError> for Watched<'_> {
    fn info(&self) -> DriveInfo {
        self.inner.info()
    }
    fn pass(
        &self,
        take: usize,
        f: &mut dyn FnMut(&odoins_filter::Sample) -> Result<(), PipelineError>,
    ) -> Result<(), PipelineError> {
        let len = take.min(self.inner.info().samples) as u64;
        self.progress.pass(len);
        let mut k = 0u64;
        let r = self.inner.pass(take, &mut |s| {
            k += 1;
            // The bar's own rate limit keeps drawing cheap; this keeps the atomic
            // updates to one per 1024 samples.
            if k & 1023 == 0 {
                self.progress.bar.set_position(k);
            }
            f(s)
        });
        self.progress.bar.set_position(len);
        r
    }
}
