//! Ctrl-C (SIGINT) and SIGTERM end a command without leaving anything behind: every staging
//! folder, temporary folder or probe file a command makes is registered here before it is
//! made, and a thread that waits for the two signals removes what is registered (and an
//! `--out` the command created, if it is then empty) before the process exits with 128 + the
//! signal's number. A commit into `--out` holds the registry, so a signal waits for it to end
//! and never sees a folder half moved.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};

/// A path to remove on a signal, and the folder to remove after it if the command created
/// it and it is then empty.
pub struct Entry {
    id: u64,
    path: PathBuf,
    created_parent: Option<PathBuf>,
}

static REGISTRY: Mutex<Vec<Entry>> = Mutex::new(Vec::new());
static NEXT_ID: AtomicU64 = AtomicU64::new(0);

/// Tries at removing a folder that the command may still be writing into.
const REMOVE_TRIES: u32 = 20;

/// Blocks SIGINT and SIGTERM in this thread and every thread it starts later, and starts the
/// thread that waits for them. Call first in `main`, before any other thread exists.
pub fn install() -> Result<(), String> {
    let set = signals();
    // SAFETY: `set` is an initialised sigset_t; a null old set is allowed.
    let r = unsafe { libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut()) };
    if r != 0 {
        return Err(format!("cannot block SIGINT and SIGTERM: error {r}"));
    }
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            let mut sig = 0;
            // SAFETY: `set` and `sig` are live locals; sigwait only reads the one, writes the other.
            while unsafe { libc::sigwait(&set, &mut sig) } != 0 {}
            let held = lock();
            for e in held.iter() {
                remove(&e.path);
                if let Some(parent) = &e.created_parent {
                    // only if empty: nothing the command did not make is lost
                    let _ = std::fs::remove_dir(parent);
                }
            }
            // the registry stays locked: no commit starts after this point
            std::process::exit(128 + sig);
        })
        .map(|_| ())
        .map_err(|e| format!("cannot start the signal thread: {e}"))
}

/// SIGINT and SIGTERM as a set.
fn signals() -> libc::sigset_t {
    // SAFETY: sigemptyset initialises the zeroed set; sigaddset adds valid signal numbers.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        set
    }
}

/// Removes a file or a folder; a folder the command is still writing into is tried again.
fn remove(path: &Path) {
    for _ in 0..REMOVE_TRIES {
        let gone = match std::fs::symlink_metadata(path) {
            Err(_) => true,
            Ok(m) if m.is_dir() => std::fs::remove_dir_all(path).is_ok(),
            Ok(_) => std::fs::remove_file(path).is_ok(),
        };
        if gone {
            return;
        }
    }
}

/// The registry, held: a signal's removal waits until it is released.
pub fn lock() -> MutexGuard<'static, Vec<Entry>> {
    REGISTRY.lock().unwrap_or_else(|e| e.into_inner())
}

/// A registered path; dropped, it is no longer removed on a signal.
pub struct Registered {
    id: u64,
}

/// Registers `path` (to be made next) for removal on a signal, and `created_parent`, a
/// folder the command is about to create for it.
pub fn register(path: &Path, created_parent: Option<&Path>) -> Registered {
    let id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
    lock().push(Entry {
        id,
        path: path.to_path_buf(),
        created_parent: created_parent.map(Path::to_path_buf),
    });
    Registered { id }
}

impl Registered {
    /// Unregisters under a registry already held (a commit's).
    pub fn release(&self, held: &mut MutexGuard<'static, Vec<Entry>>) {
        held.retain(|e| e.id != self.id);
    }
}

impl Drop for Registered {
    fn drop(&mut self) {
        self.release(&mut lock());
    }
}

/// A temporary folder, registered: removed when dropped (on an error too) and on a signal.
pub struct TempFolder {
    path: PathBuf,
    _registered: Registered,
}

impl TempFolder {
    /// Creates the empty folder `path` (an earlier one of that name removed).
    pub fn new(path: PathBuf) -> Result<Self, String> {
        let registered = register(&path, None);
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path)
            .map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        Ok(Self {
            path,
            _registered: registered,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for TempFolder {
    fn drop(&mut self) {
        remove(&self.path);
    }
}
