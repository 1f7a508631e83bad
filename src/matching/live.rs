//! Keeps the tick path's memory current: the CP index (from the store's change
//! counter), the operator's pins and the reward statistics, polled every
//! [`POLL_INTERVAL`] so a change on any replica reaches this one within a second.

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, RwLock};
use std::time::Duration;

use uuid::Uuid;

use super::index::{MatchIndex, Snapshot};
use crate::domain::{Episode, Pattern, RewardStat, RewardTable};
use crate::store::{Store, StoreResult};

/// Well under the one second a disabled CP may keep matching.
pub const POLL_INTERVAL: Duration = Duration::from_millis(250);
/// Episodes remembered per replica; the cache starts over when full.
const EPISODE_CACHE: usize = 10_000;
/// Deleted CPs remembered, so a robot running one hears it was deleted.
const DELETED_CACHE: usize = 10_000;

fn read<T: Clone>(lock: &RwLock<T>) -> T {
    lock.read()
        .map(|g| g.clone())
        .unwrap_or_else(|p| p.into_inner().clone())
}

fn write<T>(lock: &RwLock<T>, value: T) {
    match lock.write() {
        Ok(mut g) => *g = value,
        Err(p) => *p.into_inner() = value,
    }
}

#[derive(Default)]
pub struct LiveMemory {
    pub index: MatchIndex,
    pins: RwLock<Arc<HashSet<Uuid>>>,
    rewards: RwLock<Arc<RewardTable>>,
    episodes: RwLock<HashMap<Uuid, Arc<Episode>>>,
    /// Every CP the refresher knows, disabled ones included, and the ones deleted lately.
    patterns: tokio::sync::Mutex<Known>,
}

#[derive(Default)]
struct Known {
    patterns: HashMap<Uuid, Arc<Pattern>>,
    deleted: HashMap<Uuid, Arc<Pattern>>,
}

impl LiveMemory {
    pub fn pins(&self) -> Arc<HashSet<Uuid>> {
        read(&self.pins)
    }

    pub fn rewards(&self) -> Arc<RewardTable> {
        read(&self.rewards)
    }

    pub fn set_pins(&self, pins: impl IntoIterator<Item = Uuid>) {
        write(&self.pins, Arc::new(pins.into_iter().collect()));
    }

    /// A reward written on this replica counts here at once, not after the next poll.
    pub fn note_reward(&self, state: &str, cp: Uuid, stat: RewardStat) {
        let mut table = (*self.rewards()).clone();
        table.entry(state.to_owned()).or_default().insert(cp, stat);
        write(&self.rewards, Arc::new(table));
    }

    pub fn episode(&self, id: &Uuid) -> Option<Arc<Episode>> {
        self.episodes.read().ok()?.get(id).cloned()
    }

    pub fn remember_episode(&self, episode: Episode) -> Arc<Episode> {
        let episode = Arc::new(episode);
        if let Ok(mut map) = self.episodes.write() {
            if map.len() >= EPISODE_CACHE {
                map.clear();
            }
            map.insert(episode.id, episode.clone());
        }
        episode
    }

    /// Applies the CP changes since the index was built. A handler that wrote a CP
    /// calls this before answering, so this replica's next request sees the write.
    pub async fn catch_up(&self, store: &dyn Store) -> StoreResult<()> {
        let mut known = self.patterns.lock().await;
        let seq = self.index.snapshot().seq;
        let changes = store.changes_since(seq).await?;
        if changes.latest != seq || !changes.changes.is_empty() {
            for change in changes.changes {
                match change.pattern {
                    Some(p) => {
                        known.deleted.remove(&change.id);
                        known.patterns.insert(change.id, Arc::new(p));
                    }
                    None => {
                        if let Some(gone) = known.patterns.remove(&change.id) {
                            if known.deleted.len() >= DELETED_CACHE {
                                known.deleted.clear();
                            }
                            known.deleted.insert(change.id, gone);
                        }
                    }
                }
            }
            let snapshot = Snapshot::build_with_deleted(
                changes.latest,
                known.patterns.values(),
                known.deleted.values(),
            );
            self.index.replace(snapshot);
        }
        Ok(())
    }

    /// One poll: applies the CP changes since the last one and reloads pins and rewards.
    pub async fn refresh(&self, store: &dyn Store) -> StoreResult<()> {
        self.catch_up(store).await?;
        self.set_pins(store.preload_pins().await?);
        write(&self.rewards, Arc::new(store.reward_table().await?));
        Ok(())
    }

    /// Polls for the life of the process; a failed poll is logged and retried.
    pub fn spawn_refresher(self: &Arc<Self>, store: Arc<dyn Store>) -> tokio::task::JoinHandle<()> {
        let memory = Arc::downgrade(self);
        tokio::spawn(async move {
            let mut ticker = tokio::time::interval(POLL_INTERVAL);
            ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                ticker.tick().await;
                let Some(memory) = memory.upgrade() else {
                    break;
                };
                if let Err(e) = memory.refresh(store.as_ref()).await {
                    tracing::warn!(error = %e.with_causes(), "refreshing the match index failed; keeping the last one");
                }
            }
        })
    }
}
