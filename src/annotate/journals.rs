//! A team server's journals: one per person, opened and locked on the person's first
//! answer, and the lock that keeps one team server per dataset.
//!
//! Locks are the ones a single-annotator server takes on its journal (std file
//! locks, released with the process however it ends), so a single server for alice
//! and a team server cannot both append to alice.jsonl: whichever comes second is
//! refused, for that person only.

use std::collections::HashMap;
use std::fs::{File, OpenOptions, TryLockError};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use crate::data::annotations::{check_annotator, journal_path, Answer, Journal, ANNOTATIONS_DIR};
use crate::data::{At, DataError, Result};

/// The team server's lock file in the annotations directory (not a journal: only
/// `*.jsonl` are).
pub const SERVER_LOCK: &str = ".server.lock";

/// One person's open journal and the lock on it.
pub struct Held {
    /// The journal and how many lines it holds (an answer's line number is its
    /// receipt).
    journal: Mutex<(Journal, u64)>,
    _lock: File,
}

impl Held {
    /// Append one answer, synced to disk when it returns (blocking: call it off the
    /// async workers); its line number in the journal (from 1).
    pub fn append(&self, answer: &Answer) -> Result<u64> {
        let mut j = self.journal.lock().unwrap_or_else(|e| e.into_inner());
        j.0.append(answer)?;
        j.1 += 1;
        Ok(j.1)
    }
}

/// Why a person's journal cannot be had.
#[derive(Debug, thiserror::Error)]
pub enum GetError {
    /// Another server holds it (a single-annotator server under that name).
    #[error(transparent)]
    Held(DataError),
    /// The disk, or a name that is not a file name.
    #[error(transparent)]
    Data(#[from] DataError),
}

/// `name`'s journal in `dataset`, locked for this process (one server per annotator
/// and dataset: two would ask the same pairs and both append them; the lock goes with
/// the process, however it ends) and then opened. The lock comes first because
/// opening drops a cut last line, and another server's answer being written must not
/// look like one.
pub fn open_locked(dataset: &Path, name: &str) -> std::result::Result<(File, Journal), GetError> {
    check_annotator(name).map_err(|e| DataError::new(dataset, e))?;
    let path = journal_path(dataset, name);
    let parent = path.parent().expect("a journal has a directory");
    std::fs::create_dir_all(parent).at(parent)?;
    let lock = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .at(&path)?;
    try_lock(&lock, &path, || {
        format!("another `mpeds annotate` is labelling as {name} (one server per annotator)")
    })
    .map_err(GetError::Held)?;
    Ok((lock, Journal::open(dataset, name)?))
}

pub struct Journals {
    dataset: PathBuf,
    _server_lock: File,
    open: Mutex<HashMap<String, Arc<Held>>>,
}

/// Take `file`'s lock, or say who holds it.
fn try_lock(file: &File, path: &Path, held_by: impl FnOnce() -> String) -> Result<()> {
    match file.try_lock() {
        Ok(()) => Ok(()),
        Err(TryLockError::WouldBlock) => Err(DataError::new(path, held_by())),
        Err(TryLockError::Error(e)) => Err(DataError::new(path, e)),
    }
}

impl Journals {
    /// The team's journals of `dataset`; an error if another team server has them.
    pub fn open(dataset: &Path) -> Result<Journals> {
        let dir = dataset.join(ANNOTATIONS_DIR);
        std::fs::create_dir_all(&dir).at(&dir)?;
        let path = dir.join(SERVER_LOCK);
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .at(&path)?;
        try_lock(&file, &path, || {
            "another `mpeds annotate` serves this dataset's team (one team server per dataset)"
                .to_string()
        })?;
        Ok(Journals {
            dataset: dataset.to_path_buf(),
            _server_lock: file,
            open: Mutex::new(HashMap::new()),
        })
    }

    /// `name`'s journal, opened (a cut last line dropped) and locked on first use;
    /// an error if a single-annotator server is labelling as `name`.
    pub fn get(&self, name: &str) -> std::result::Result<Arc<Held>, GetError> {
        let mut open = self.open.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(h) = open.get(name) {
            return Ok(h.clone());
        }
        let (lock, journal) = open_locked(&self.dataset, name)?;
        let path = journal.path().to_path_buf();
        // Opening dropped a cut last line: every line left ends in a newline.
        let lines = std::fs::read(&path)
            .at(&path)?
            .iter()
            .filter(|&&b| b == b'\n')
            .count() as u64;
        let held = Arc::new(Held {
            journal: Mutex::new((journal, lines)),
            _lock: lock,
        });
        open.insert(name.to_string(), held.clone());
        Ok(held)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::annotations::{read_journal, Choice};

    fn answer(who: &str, query: u32) -> Answer {
        Answer {
            query,
            a: query,
            b: query + 1,
            choice: Choice::A,
            annotator: who.into(),
            shown_at_ms: 1,
            answered_at_ms: 2,
            gold: false,
        }
    }

    #[test]
    fn one_team_server_per_dataset_and_one_writer_per_journal() {
        let dir = tempfile::tempdir().unwrap();
        let team = Journals::open(dir.path()).unwrap();
        let err = Journals::open(dir.path()).err().unwrap().to_string();
        assert!(err.contains("one team server per dataset"), "{err}");
        // Opened on first use, the same one after.
        let alice = team.get("alice").unwrap();
        assert_eq!(alice.append(&answer("alice", 0)).unwrap(), 1);
        let again = team.get("alice").unwrap();
        assert_eq!(
            again.append(&answer("alice", 1)).unwrap(),
            2,
            "line numbers"
        );
        let (got, _) = read_journal(&journal_path(dir.path(), "alice")).unwrap();
        assert_eq!(got, vec![answer("alice", 0), answer("alice", 1)]);
        // A single-annotator server holds bob's journal: the team cannot write it.
        let single = Journal::open(dir.path(), "bob").unwrap();
        let lock = File::open(single.path()).unwrap();
        lock.try_lock().unwrap();
        let err = team.get("bob").err().unwrap().to_string();
        assert!(err.contains("labelling as bob"), "{err}");
        drop(lock);
        assert!(team.get("bob").is_ok(), "free once that server is gone");
        // Names are file names.
        assert!(team.get("../x").is_err());
        // The lock file is not a journal.
        let listed = crate::data::annotations::journals(dir.path()).unwrap();
        assert_eq!(listed.len(), 2);
        drop(team);
        assert!(
            Journals::open(dir.path()).is_ok(),
            "released with the server"
        );
    }
}
