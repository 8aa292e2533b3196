//! The supervisor of `hitter run`: child processes sharing one iceoryx2
//! root, stopped together when one fails or a signal arrives.

use crate::error::{Result, RuntimeError};
use mocap_io::{Bus, BusSettings};
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// How long children have to stop after SIGTERM before they are killed.
const TERM_GRACE: Duration = Duration::from_secs(10);

/// Child processes sharing one iceoryx2 root.
pub struct Supervisor {
    root: PathBuf,
    fresh_root: bool,
    children: Vec<(String, Child)>,
}

impl Supervisor {
    /// Children under `ipc_root` (default: a fresh directory per run, removed
    /// at the end).
    pub fn new(ipc_root: Option<&Path>) -> Result<Self> {
        let root = match ipc_root {
            Some(r) => r.to_path_buf(),
            None => std::env::temp_dir().join(format!("hitter-ipc-{}", std::process::id())),
        };
        std::fs::create_dir_all(&root).map_err(RuntimeError::io(&root))?;
        Ok(Self {
            root,
            fresh_root: ipc_root.is_none(),
            children: Vec::new(),
        })
    }

    /// The shared iceoryx2 root (also where settings files for the children go).
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Writes `value` as JSON into the root (to a temporary file renamed into
    /// place) for the children to read; returns its path.
    pub fn write_settings(&self, name: &str, value: &impl serde::Serialize) -> Result<PathBuf> {
        let path = self.root.join(name);
        let tmp = self.root.join(format!(".{name}.tmp"));
        let text = serde_json::to_string_pretty(value)
            .map_err(|e| RuntimeError::Settings(format!("cannot serialize {name}: {e}")))?;
        std::fs::write(&tmp, text).map_err(RuntimeError::io(&tmp))?;
        std::fs::rename(&tmp, &path).map_err(RuntimeError::io(&path))?;
        Ok(path)
    }

    /// Starts `command` (its environment gets `HITTER_IPC_ROOT`) as `name`.
    pub fn spawn(&mut self, name: &str, mut command: Command) -> Result<()> {
        let child = command
            .env("HITTER_IPC_ROOT", &self.root)
            .spawn()
            .map_err(|e| RuntimeError::Peer(format!("cannot start {name}: {e}")))?;
        self.children.push((name.to_string(), child));
        Ok(())
    }

    /// Waits for every child; on SIGINT/SIGTERM or when one fails, sends the
    /// others SIGTERM (the recorder then closes its log), and SIGKILL to any
    /// still running [`TERM_GRACE`] later.
    pub fn supervise(mut self) -> Result<()> {
        let settings = BusSettings {
            root: Some(self.root.clone()),
            buffer: None,
        };
        let bus = Bus::open(&format!("hitter-run-{}", std::process::id()), &settings)?;
        let mut failed = None;
        let mut stopping: Option<Instant> = None;
        let mut killed = false;
        while !self.children.is_empty() {
            match stopping {
                None => {
                    if !bus.wait(Duration::from_millis(20)) {
                        stopping = Some(Instant::now());
                        self.children.iter().for_each(|(_, c)| terminate(c));
                    }
                }
                Some(since) => {
                    std::thread::sleep(Duration::from_millis(20));
                    if !killed && since.elapsed() > TERM_GRACE {
                        killed = true;
                        for (_, c) in &mut self.children {
                            let _ = c.kill(); // already gone: nothing to do
                        }
                    }
                }
            }
            let mut i = 0;
            while i < self.children.len() {
                if let Some(status) = self.children[i].1.try_wait().map_err(|e| {
                    RuntimeError::Peer(format!("cannot wait for {}: {e}", self.children[i].0))
                })? {
                    let (name, _) = self.children.remove(i);
                    if !status.success() && failed.is_none() && stopping.is_none() {
                        failed = Some(format!("{name} failed: {status}"));
                        stopping = Some(Instant::now());
                        self.children.iter().for_each(|(_, c)| terminate(c));
                    }
                } else {
                    i += 1;
                }
            }
        }
        drop(bus);
        if self.fresh_root {
            // Best effort: a leftover directory in the temp dir harms nothing.
            let _ = std::fs::remove_dir_all(&self.root);
        }
        match failed {
            Some(f) => Err(RuntimeError::Peer(f)),
            None => Ok(()),
        }
    }
}

/// Sends SIGTERM to a child process.
fn terminate(child: &Child) {
    #[cfg(unix)]
    // SAFETY: kill(2) with a pid we spawned and still own (not yet reaped) and
    // a valid signal number has no memory-safety preconditions.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 23: `hitter run` sent SIGTERM once and never escalated. A child
    /// that fails stops the others; one that ignores SIGTERM is killed after
    /// the grace period, and the failure is reported.
    #[test]
    fn a_failed_child_stops_the_rest_and_sigterm_escalates_to_sigkill() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = Supervisor::new(Some(&dir.path().join("ipc"))).unwrap();
        let mut stubborn = Command::new("sh");
        stubborn.args(["-c", "trap '' TERM; while :; do sleep 1; done"]);
        s.spawn("stubborn", stubborn).unwrap();
        let mut failing = Command::new("sh");
        failing.args(["-c", "sleep 0.2; exit 3"]);
        s.spawn("failing", failing).unwrap();
        // Without the escalation the stubborn child would run for ever.
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || tx.send(s.supervise().map_err(|e| e.to_string())));
        let result = rx
            .recv_timeout(TERM_GRACE + Duration::from_secs(60))
            .expect("the supervisor did not kill a child that ignores SIGTERM");
        let err = result.unwrap_err();
        assert!(err.contains("failing failed"), "{err}");
    }
}
