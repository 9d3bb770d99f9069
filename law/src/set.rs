//! A set of agent ids: fixed capacity ([`MAX_AGENTS`]), no heap, `Copy`, so that it
//! travels in a tick or an attack order as it is and costs nothing per step.

use crate::MAX_AGENTS;
use thiserror::Error;

const WORDS: usize = MAX_AGENTS / 64;

/// Agent ids below [`MAX_AGENTS`], as a bit set. Every insertion is checked: an id
/// out of range is an error, never a silently dropped or wrapped bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct AgentSet {
    words: [u64; WORDS],
}

/// Why a set cannot be made.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum AgentSetError {
    /// Occurs when an id is not below [`MAX_AGENTS`].
    #[error("agent id {id} is out of range: ids run 0..{MAX_AGENTS}")]
    OutOfRange {
        /// The id.
        id: usize,
    },
}

impl Default for AgentSet {
    fn default() -> Self {
        AgentSet::EMPTY
    }
}

impl AgentSet {
    /// Words of the wire form ([`AgentSet::words`]).
    pub const WORDS: usize = WORDS;
    /// No agent.
    pub const EMPTY: AgentSet = AgentSet { words: [0; WORDS] };

    /// The set of `ids` (repeats are harmless).
    pub fn from_ids(ids: &[usize]) -> Result<AgentSet, AgentSetError> {
        let mut s = AgentSet::EMPTY;
        for &id in ids {
            s.insert(id)?;
        }
        Ok(s)
    }

    /// Adds `id`.
    pub fn insert(&mut self, id: usize) -> Result<(), AgentSetError> {
        if id >= MAX_AGENTS {
            return Err(AgentSetError::OutOfRange { id });
        }
        self.words[id / 64] |= 1 << (id % 64);
        Ok(())
    }

    /// Whether `id` is in the set (false for any id out of range).
    pub fn contains(&self, id: usize) -> bool {
        id < MAX_AGENTS && self.words[id / 64] & (1 << (id % 64)) != 0
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.words.iter().all(|&w| w == 0)
    }

    /// Number of ids.
    pub fn len(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// The ids, ascending.
    pub fn iter(&self) -> impl Iterator<Item = usize> + '_ {
        (0..MAX_AGENTS).filter(|&id| self.contains(id))
    }

    /// The wire form: bit i of the set is bit i % 64 of word i / 64.
    pub fn words(&self) -> [u64; WORDS] {
        self.words
    }

    /// The set of a wire form ([`AgentSet::words`]); every bit is a valid id.
    pub fn from_words(words: [u64; WORDS]) -> AgentSet {
        AgentSet { words }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_checked_and_round_trip_through_the_wire_form() {
        let s = AgentSet::from_ids(&[700, 6, 10, 6]).unwrap();
        assert_eq!(s.iter().collect::<Vec<_>>(), vec![6, 10, 700]);
        assert_eq!(s.len(), 3);
        assert!(s.contains(6) && !s.contains(7) && !s.contains(MAX_AGENTS + 5));
        assert_eq!(AgentSet::from_words(s.words()), s);
        assert_eq!(
            AgentSet::from_ids(&[3, MAX_AGENTS]),
            Err(AgentSetError::OutOfRange { id: MAX_AGENTS })
        );
        assert!(AgentSet::EMPTY.is_empty() && !s.is_empty());
        let mut t = AgentSet::EMPTY;
        t.insert(MAX_AGENTS - 1).unwrap();
        assert_eq!(t.words()[AgentSet::WORDS - 1], 1 << 63);
    }
}
