//! A request to stop the bake (SIGINT/SIGTERM, set by the command line's signal handler):
//! a flag, checked by the direction loop before each batch of directions, by the direct
//! pass between batches of shadow maps, and by the output writer between files, so the
//! bake stops at a point where nothing is half-written and the caller can clean up. The handler does nothing else; signal handlers may do very little
//! safely, and a process killed mid-write is what this replaces.
//!
//! It is one flag per process because signals are delivered per process.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Asks the running bake to stop (safe to call from a signal handler's thread).
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}

/// Whether a stop was asked for.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}
