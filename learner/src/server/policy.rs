//! The published policy versions: the newest few as safetensors bytes, and a watch channel
//! that wakes everyone waiting for a newer one.

use std::collections::BTreeMap;

use prost::bytes::Bytes;
use tokio::sync::watch;

/// Kept policy versions.
#[derive(Debug)]
pub struct PolicyBoard {
    versions: BTreeMap<u64, Bytes>,
    keep: usize,
    latest: watch::Sender<u64>,
}

impl PolicyBoard {
    /// A board keeping the newest `keep` versions (at least 1).
    pub fn new(keep: usize) -> Self {
        PolicyBoard {
            versions: BTreeMap::new(),
            keep: keep.max(1),
            latest: watch::Sender::new(0),
        }
    }

    /// Publishes `weights` as `version` and forgets versions beyond the newest `keep`.
    pub fn publish(&mut self, version: u64, weights: Bytes) {
        self.versions.insert(version, weights);
        while self.versions.len() > self.keep {
            self.versions.pop_first();
        }
        self.latest.send_replace(version);
    }

    /// Adds `weights` as an older `version`: the newest version stays what it was, and the
    /// next [`PolicyBoard::publish`] forgets it like any other beyond the newest `keep`.
    pub fn insert(&mut self, version: u64, weights: Bytes) {
        self.versions.insert(version, weights);
    }

    /// Version `v`, if kept.
    pub fn get(&self, version: u64) -> Option<Bytes> {
        self.versions.get(&version).cloned()
    }

    /// Kept versions newer than `after` (all when `None`), oldest first.
    pub fn newer(&self, after: Option<u64>) -> Vec<(u64, Bytes)> {
        self.versions
            .iter()
            .filter(|(v, _)| after.is_none_or(|a| **v > a))
            .map(|(v, b)| (*v, b.clone()))
            .collect()
    }

    /// The oldest and newest kept versions.
    pub fn range(&self) -> Option<(u64, u64)> {
        Some((
            *self.versions.first_key_value()?.0,
            *self.versions.last_key_value()?.0,
        ))
    }

    /// A receiver of the newest version number.
    pub fn subscribe(&self) -> watch::Receiver<u64> {
        self.latest.subscribe()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_newest_versions_and_wakes_watchers() {
        let mut board = PolicyBoard::new(2);
        let mut rx = board.subscribe();
        board.publish(0, Bytes::from_static(b"a"));
        board.publish(1, Bytes::from_static(b"b"));
        board.publish(2, Bytes::from_static(b"c"));
        assert!(rx.has_changed().unwrap());
        assert_eq!(*rx.borrow_and_update(), 2);
        assert_eq!(board.range(), Some((1, 2)));
        assert!(board.get(0).is_none());
        assert_eq!(board.get(1).unwrap(), "b");
        let newer: Vec<u64> = board.newer(Some(1)).into_iter().map(|(v, _)| v).collect();
        assert_eq!(newer, [2]);
        assert_eq!(board.newer(None).len(), 2);
        // An older version put back for a replayed plan: kept, the newest unchanged.
        board.insert(0, Bytes::from_static(b"a"));
        assert_eq!(board.get(0).unwrap(), "a");
        assert_eq!(*board.subscribe().borrow(), 2);
        board.publish(3, Bytes::from_static(b"d"));
        assert_eq!(board.range(), Some((2, 3)));
    }
}
