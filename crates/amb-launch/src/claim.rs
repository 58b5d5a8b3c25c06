//! One rig per instance, one rig per bus: each process of a rig claims
//! its place exclusively before it opens a link.
//!
//! A claim is a lock file `<dir>/<key>.<role>.lock` held with `flock(2)`
//! (`LOCK_EX | LOCK_NB`) and holding the owner's PID. The key is
//! `iox-<instance>` over iceoryx2 and `can-<iface>` over SocketCAN; the
//! roles are `rig` (the launcher), `plant` and `ctrl`. A second claim of
//! the same place is refused at once (exit 2) with the PID that holds it.
//! The kernel drops a lock when its process dies, however it dies, so a
//! claim left by a dead process is taken over by the next one; a claim
//! released normally also removes its file, and [`sweep`] removes the
//! files of dead holders.
//!
//! The directory is `$AMB_CLAIM_DIR`, else `<temp dir>/amb-claims`.
use std::fs::File;
use std::os::unix::fs::MetadataExt;
use std::os::unix::io::AsRawFd;
use std::path::PathBuf;

use crate::args::{CommonArgs, LinkKind};
use crate::{refuse, LaunchError, Result};

/// Which process of a rig holds a claim.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// The launcher (`amb hil`).
    Rig,
    /// The plant process.
    Plant,
    /// The controller process.
    Ctrl,
}

impl Role {
    fn long_name(self) -> &'static str {
        match self {
            Role::Rig => "launcher",
            Role::Plant => "plant",
            Role::Ctrl => "controller",
        }
    }

    fn name(self) -> &'static str {
        match self {
            Role::Rig => "rig",
            Role::Plant => "plant",
            Role::Ctrl => "ctrl",
        }
    }
}

/// The longest instance name, characters.
pub const MAX_INSTANCE_LEN: usize = 64;

/// Checks an instance name: 1 ..= 64 characters of `A-Z a-z 0-9 _ -`, so
/// it names one iceoryx2 service folder and one claim file and nothing
/// else (no `/`, no `..`).
pub fn check_instance(name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && name.len() <= MAX_INSTANCE_LEN
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if !ok {
        let shown: String = name.chars().take(MAX_INSTANCE_LEN + 1).collect();
        refuse!(
            "--instance {shown:?} is not allowed (allowed: 1 ..= {MAX_INSTANCE_LEN} characters of A-Z a-z 0-9 _ -)"
        );
    }
    Ok(())
}

/// The place a run of `args` takes: `iox-<instance>` or `can-<iface>`
/// (`None` for the in-process link, which shares nothing).
pub fn key(args: &CommonArgs, instance: &str) -> Option<String> {
    match args.link {
        LinkKind::Inproc | LinkKind::Pil => None,
        LinkKind::Iceoryx2 => Some(format!("iox-{instance}")),
        LinkKind::Can => Some(format!("can-{}", args.iface)),
    }
}

fn dir() -> PathBuf {
    std::env::var_os("AMB_CLAIM_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("amb-claims"))
}

fn path(key: &str, role: Role) -> PathBuf {
    dir().join(format!("{key}.{}.lock", role.name()))
}

/// A held claim; dropping it releases the lock and removes the file.
#[derive(Debug)]
pub struct Claim {
    file: File,
    path: PathBuf,
}

fn flock(f: &File, op: libc::c_int) -> bool {
    // SAFETY: flock(2) on an open file descriptor.
    unsafe { libc::flock(f.as_raw_fd(), op) == 0 }
}

/// What a claim file says of its holder: PID and command.
fn holder(path: &std::path::Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut it = text.lines();
    let pid = it.next().unwrap_or("?").trim().to_string();
    let what = it.next().unwrap_or("").trim().to_string();
    if what.is_empty() {
        format!("PID {pid}")
    } else {
        format!("PID {pid} ({what})")
    }
}

impl Claim {
    /// Takes place `key` for `role`, or refuses (exit 2) naming the PID
    /// that holds it. `what` is written beside the PID (e.g. `amb-plant`).
    pub fn take(key: &str, role: Role, what: &str) -> Result<Claim> {
        let d = dir();
        std::fs::create_dir_all(&d)
            .map_err(|e| LaunchError::io(format!("creating {}", d.display()), e))?;
        let path = path(key, role);
        // Opened, locked, then checked to be still the file at `path`: a
        // holder that released meanwhile has removed it, so try again.
        for _ in 0..100 {
            let file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(|e| LaunchError::io(format!("opening {}", path.display()), e))?;
            if !flock(&file, libc::LOCK_EX | libc::LOCK_NB) {
                let place = match key.split_once('-') {
                    Some(("can", iface)) => format!("CAN interface {iface} (one rig per bus)"),
                    Some((_, inst)) => format!("instance {inst:?}"),
                    None => key.to_string(),
                };
                refuse!(
                    "{place} is taken: its {} is held by {} (claim {}); stop that run, or choose another --instance or --iface",
                    role.long_name(),
                    holder(&path),
                    path.display(),
                );
            }
            let same = match (file.metadata(), std::fs::metadata(&path)) {
                (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
                _ => false,
            };
            if !same {
                continue;
            }
            use std::io::{Seek, Write};
            let mut f = &file;
            let text = format!("{}\n{what}\n", std::process::id());
            let w = f
                .set_len(0)
                .and_then(|_| f.seek(std::io::SeekFrom::Start(0)))
                .and_then(|_| f.write_all(text.as_bytes()));
            w.map_err(|e| LaunchError::io(format!("writing {}", path.display()), e))?;
            return Ok(Claim { file, path });
        }
        Err(LaunchError::Peer(format!(
            "{} changed hands 100 times while being claimed",
            path.display()
        )))
    }

    /// Where the claim file is.
    pub fn path(&self) -> &std::path::Path {
        &self.path
    }
}

impl Drop for Claim {
    fn drop(&mut self) {
        // Removed while still locked: a waiter then finds another file at
        // the path and starts over.
        let _ = std::fs::remove_file(&self.path);
        flock(&self.file, libc::LOCK_UN);
    }
}

/// A claim that also sweeps its key ([`sweep`]) when released: what a
/// plant or controller holds.
#[derive(Debug)]
pub struct Swept {
    claim: Option<Claim>,
    key: String,
}

impl Swept {
    /// [`Claim::take`], swept on drop.
    pub fn take(key: String, role: Role, what: &str) -> Result<Swept> {
        let claim = Some(Claim::take(&key, role, what)?);
        Ok(Swept { claim, key })
    }
}

impl Drop for Swept {
    fn drop(&mut self) {
        drop(self.claim.take());
        sweep(&self.key);
    }
}

/// Removes the claim files of `key` whose holders are gone (a process
/// killed by a signal cannot remove its own); held ones stay.
pub fn sweep(key: &str) {
    for role in [Role::Rig, Role::Plant, Role::Ctrl] {
        let p = path(key, role);
        if p.exists() {
            if let Ok(c) = Claim::take(key, role, "sweep") {
                drop(c);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instance_names_that_leave_their_folder_are_refused() {
        for bad in ["", "../../etc", "a/b", ".", "x y", &"n".repeat(65)] {
            let e = check_instance(bad).unwrap_err();
            assert_eq!(e.kind(), crate::ExitKind::BadInput, "{bad:?}");
            assert!(e.to_string().contains("allowed"), "{e}");
        }
        assert!(e_len_shown());
        for good in ["default", "hil-123", "rig_A", &"n".repeat(64)] {
            check_instance(good).unwrap();
        }
    }

    /// A megabyte name is not echoed whole.
    fn e_len_shown() -> bool {
        let e = check_instance(&"n".repeat(1 << 20))
            .unwrap_err()
            .to_string();
        e.len() < 300
    }

    #[test]
    fn a_second_claim_is_refused_with_the_holders_pid_and_a_released_one_is_gone() {
        let key = format!("unit-{}", std::process::id());
        let a = Claim::take(&key, Role::Plant, "first").unwrap();
        let e = Claim::take(&key, Role::Plant, "second").unwrap_err();
        assert_eq!(e.kind(), crate::ExitKind::BadInput);
        let msg = e.to_string();
        assert!(
            msg.contains(&format!("PID {} (first)", std::process::id())),
            "{msg}"
        );
        // Another role of the same key is free.
        let b = Claim::take(&key, Role::Ctrl, "ctrl").unwrap();
        let p = a.path().to_path_buf();
        drop(a);
        assert!(!p.exists());
        let c = Claim::take(&key, Role::Plant, "third").unwrap();
        drop((b, c));
        sweep(&key);
    }
}
