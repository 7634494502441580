//! Exit codes: 2 for bad input (files, flags, values), 1 for anything else.

use std::fmt;

/// Marks an error as caused by the user's input (exit code 2).
#[derive(Debug)]
pub struct InputError(pub String);

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}

/// Builds an input error from anything printable.
pub fn input(msg: impl fmt::Display) -> anyhow::Error {
    anyhow::Error::new(InputError(msg.to_string()))
}

pub fn exit_code(e: &anyhow::Error) -> u8 {
    if e.chain().any(|c| c.downcast_ref::<InputError>().is_some()) {
        2
    } else {
        1
    }
}

/// Where the panic hook leaves the message of a panic (for the one-line error in `main`).
pub type PanicSlot = std::sync::Arc<std::sync::Mutex<Option<String>>>;

/// Replaces the default panic output (a multi-line backtrace hint) with a recorded message.
pub fn install_panic_hook() -> PanicSlot {
    let slot: PanicSlot = std::sync::Arc::default();
    let s = slot.clone();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let msg = payload
            .downcast_ref::<&str>()
            .map(|m| m.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "panic".into());
        let at = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        if let Ok(mut g) = s.lock() {
            g.get_or_insert(format!("{msg}{at}"));
        }
    }));
    slot
}

/// The message recorded by the hook.
pub fn panic_message(slot: &PanicSlot) -> String {
    slot.lock()
        .ok()
        .and_then(|g| g.clone())
        .unwrap_or_else(|| "panic".into())
        .replace('\n', " ")
}
