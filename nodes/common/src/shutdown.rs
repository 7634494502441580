//! Shutdown on SIGINT/SIGTERM: a flag the nodes check in their loops.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Set by SIGINT or SIGTERM; nodes check it in their loops and finish cleanly.
#[derive(Clone, Debug)]
pub struct Shutdown(Arc<AtomicBool>);

impl Shutdown {
    /// Registers SIGINT and SIGTERM handlers.
    pub fn install() -> std::io::Result<Shutdown> {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(sig, Arc::clone(&flag))?;
        }
        Ok(Shutdown(flag))
    }

    /// Catches SIGXFSZ, whose default action kills the process when a write goes past the
    /// file size limit (`RLIMIT_FSIZE`, e.g. `prlimit --fsize`): caught, the write fails with
    /// `EFBIG` ("File too large") and the node can report it and keep what it wrote. The flag
    /// is set once that happened.
    pub fn catch_file_size_limit() -> std::io::Result<Arc<AtomicBool>> {
        let flag = Arc::new(AtomicBool::new(false));
        signal_hook::flag::register(signal_hook::consts::SIGXFSZ, Arc::clone(&flag))?;
        Ok(flag)
    }

    /// A flag not tied to signals (tests, in-process use).
    pub fn manual() -> Shutdown {
        Shutdown(Arc::new(AtomicBool::new(false)))
    }

    pub fn requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    pub fn request(&self) {
        self.0.store(true, Ordering::Relaxed)
    }
}
