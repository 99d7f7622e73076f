//! Standard output that a closed pipe (`drivespace validate F | head -c1`) ends quietly:
//! once a write fails with `BrokenPipe`, the rest is dropped and the command still succeeds.
//! Any other write error is kept and returned by [`super::run`].

use std::io::Write;
use std::sync::Mutex;

static STATE: Mutex<(bool, Option<std::io::Error>)> = Mutex::new((false, None));

pub fn emit(s: &str) {
    let mut st = STATE.lock().unwrap_or_else(|e| e.into_inner());
    if st.0 || st.1.is_some() {
        return;
    }
    let mut out = std::io::stdout().lock();
    match out.write_all(s.as_bytes()).and_then(|_| out.flush()) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => st.0 = true,
        Err(e) => st.1 = Some(e),
    }
}

/// The first write error other than a closed pipe.
pub fn take_error() -> Option<std::io::Error> {
    STATE.lock().unwrap_or_else(|e| e.into_inner()).1.take()
}
