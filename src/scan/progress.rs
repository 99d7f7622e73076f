//! The progress bar of a scan's or a shard's evaluation (stderr, where it is a terminal).

/// A progress bar over the cells of a chunked evaluation (hidden off a terminal).
pub fn progress_bar(cells: u64) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::new(cells);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} evaluating [{bar:40}] {percent}% {per_sec} cells, eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b
}
