//! Keeps the tick path's memory current: the CP index (from the store's change
//! counter), the operator's pins and the reward statistics, polled every
//! [`POLL_INTERVAL`] so a change on any replica reaches this one within a second.

use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::{Arc, RwLock};
use std::time::{Duration, Instant};

use uuid::Uuid;

use super::index::{MatchIndex, Snapshot};
use crate::domain::{Episode, Pattern, RewardStat, RewardTable};
use crate::store::{Change, Store, StoreResult};

/// Well under the one second a disabled CP may keep matching.
pub const POLL_INTERVAL: Duration = Duration::from_millis(250);
/// The ages at which a shared store's feed is read again. On Cassandra a JanusGraph commit's
/// rows land one by one: a poll can read the change counter, or a CP's `listed` edge, before
/// the CP itself, and then moves past it for good. So each stretch of the feed is read again
/// after a second, which keeps a missed change close to the one-second promise, and after
/// 15 s: one write attempt lands or fails within the driver's request timeout (15 s,
/// `scripts/cluster/janusgraph-cql.properties.in`).
pub const REREAD_AFTER: [Duration; 2] = [Duration::from_secs(1), Duration::from_secs(15)];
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
    /// The ages at which each stretch of the feed is read again (see [`REREAD_AFTER`]);
    /// never when empty.
    reread_after: Vec<Duration>,
}

#[derive(Default)]
struct Known {
    patterns: HashMap<Uuid, Arc<Pattern>>,
    deleted: HashMap<Uuid, Arc<Pattern>>,
    /// The change each CP was last read at, deletions included, so that reading a change
    /// again changes nothing and an older read never brings a deleted CP back.
    read_at: HashMap<Uuid, u64>,
    /// Per age of `reread_after`: every change up to this one has been read again at it.
    reread_upto: Vec<u64>,
    /// The counters polls read that some age has not read again yet, oldest first, with when.
    counters: VecDeque<(Instant, u64)>,
}

impl Known {
    /// Whether the index must be rebuilt for this change.
    fn apply(&mut self, change: Change) -> bool {
        if self.read_at.get(&change.id) >= Some(&change.seq) {
            return false;
        }
        self.read_at.insert(change.id, change.seq);
        match change.pattern {
            Some(p) => {
                self.deleted.remove(&change.id);
                self.patterns.insert(change.id, Arc::new(p));
                true
            }
            None => {
                let Some(gone) = self.patterns.remove(&change.id) else {
                    return false;
                };
                if self.deleted.len() >= DELETED_CACHE {
                    self.deleted.clear();
                }
                self.deleted.insert(change.id, gone);
                true
            }
        }
    }

    /// Whether the index must be rebuilt for these changes.
    fn apply_all(&mut self, changes: Vec<Change>) -> bool {
        changes
            .into_iter()
            .fold(false, |changed, change| self.apply(change) | changed)
    }

    /// The latest counter a poll read at least `age` ago.
    fn counter_read_before(&self, age: Duration) -> Option<u64> {
        self.counters
            .iter()
            .take_while(|(read, _)| read.elapsed() >= age)
            .last()
            .map(|&(_, counter)| counter)
    }
}

impl LiveMemory {
    /// For `store`: a shared one's feed is read again at [`REREAD_AFTER`].
    pub fn for_store(store: &dyn Store) -> Self {
        let ages = if store.shared() {
            &REREAD_AFTER[..]
        } else {
            &[]
        };
        Self::rereading_after(ages)
    }

    /// One whose feed is read again at each of these ages (tests set them short).
    fn rereading_after(ages: &[Duration]) -> Self {
        Self {
            reread_after: ages.to_vec(),
            patterns: tokio::sync::Mutex::new(Known {
                reread_upto: vec![0; ages.len()],
                ..Known::default()
            }),
            ..Self::default()
        }
    }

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
        let changed = known.apply_all(changes.changes) | (changes.latest != seq);
        if !self.reread_after.is_empty() && changes.latest > seq {
            known.counters.push_back((Instant::now(), changes.latest));
        }
        if changed {
            self.rebuild(&known, changes.latest);
        }
        Ok(())
    }

    /// Reads each stretch of the feed again that has reached an age of `reread_after`.
    async fn reread_settled(&self, store: &dyn Store) -> StoreResult<()> {
        for (stage, &age) in self.reread_after.iter().enumerate() {
            let (after, upto) = {
                let known = self.patterns.lock().await;
                match known.counter_read_before(age) {
                    Some(upto) if upto > known.reread_upto[stage] => {
                        (known.reread_upto[stage], upto)
                    }
                    _ => continue,
                }
            };
            // Without the lock: the first stretch holds every CP, and polls and writes must
            // not wait for it. What a poll applies meanwhile is newer, and `apply` keeps it.
            let again = store.changes_between(after, Some(upto)).await?;
            let mut known = self.patterns.lock().await;
            let changed = known.apply_all(again.changes);
            known.reread_upto[stage] = upto;
            let done = known.reread_upto.iter().copied().min().unwrap_or(upto);
            known.counters.retain(|&(_, counter)| counter > done);
            if changed {
                tracing::info!(
                    upto,
                    after_ms = age.as_millis() as u64,
                    "a CP change reached the feed after a poll had passed it; indexed now"
                );
                self.rebuild(&known, self.index.snapshot().seq);
            }
        }
        Ok(())
    }

    fn rebuild(&self, known: &Known, seq: u64) {
        let snapshot =
            Snapshot::build_with_deleted(seq, known.patterns.values(), known.deleted.values());
        self.index.replace(snapshot);
    }

    /// One poll: applies the CP changes since the last one and reloads pins and rewards.
    pub async fn refresh(&self, store: &dyn Store) -> StoreResult<()> {
        self.catch_up(store).await?;
        self.set_pins(store.preload_pins().await?);
        write(&self.rewards, Arc::new(store.reward_table().await?));
        Ok(())
    }

    /// Polls for the life of the process and, when the feed is read again, re-reads it in a
    /// loop of its own, so that a long re-read never holds up the polls. A failed round is
    /// logged and retried.
    pub fn spawn_refresher(self: &Arc<Self>, store: Arc<dyn Store>) {
        self.spawn_every_poll(store.clone(), Round::Poll);
        if !self.reread_after.is_empty() {
            self.spawn_every_poll(store, Round::Reread);
        }
    }

    fn spawn_every_poll(self: &Arc<Self>, store: Arc<dyn Store>, round: Round) {
        let memory = Arc::downgrade(self);
        tokio::spawn(async move {
            let mut ticker = tokio::time::interval(POLL_INTERVAL);
            ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                ticker.tick().await;
                let Some(memory) = memory.upgrade() else {
                    break;
                };
                let done = match round {
                    Round::Poll => memory.refresh(store.as_ref()).await,
                    Round::Reread => memory.reread_settled(store.as_ref()).await,
                };
                if let Err(e) = done {
                    tracing::warn!(error = %e.with_causes(), ?round, "refreshing the match index failed; keeping the last one");
                }
            }
        });
    }
}

/// What a refresher loop does each time.
#[derive(Debug, Clone, Copy)]
enum Round {
    Poll,
    Reread,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::{Actor, PatternContent};
    use crate::store::PatternStore;
    use crate::store::embedded::EmbeddedStore;

    fn content(object: &str) -> PatternContent {
        let cp = serde_json::json!({
            "name": "name",
            "situation": [{"object": object}],
            "steps": [{"robot": {"action": "Pick up <object>"}}],
        });
        crate::domain::parse_pattern_json(cp).unwrap()
    }

    /// The re-read runs beside polls, so it can apply a CP's older state after a poll applied
    /// a newer one, or its deletion.
    #[test]
    fn an_older_read_of_a_cp_changes_nothing() {
        let pattern = |version| Pattern {
            id: Uuid::nil(),
            status: crate::domain::Status::Active,
            status_reason: None,
            version,
            created_at: chrono::Utc::now(),
            updated_at: chrono::Utc::now(),
            episode_id: None,
            content: content("Large rock"),
        };
        let change = |seq, p: Option<Pattern>| Change {
            seq,
            id: Uuid::nil(),
            pattern: p,
        };
        let mut known = Known::default();
        assert!(known.apply(change(1, Some(pattern(1)))));
        assert!(known.apply(change(2, Some(pattern(2)))));
        assert!(
            !known.apply(change(1, Some(pattern(1)))),
            "an older version"
        );
        assert_eq!(known.patterns[&Uuid::nil()].version, 2);
        assert!(known.apply(change(3, None)));
        assert!(!known.apply(change(2, Some(pattern(2)))), "a deleted CP");
        assert!(known.patterns.is_empty());
        assert_eq!(known.deleted[&Uuid::nil()].version, 2);
    }

    async fn create(store: &EmbeddedStore, object: &str) -> Uuid {
        let cp = store
            .create_pattern(content(object), None, &Actor::cli())
            .await;
        cp.unwrap().id
    }

    /// On Cassandra a commit's rows can reach a reader after its change counter, and a poll
    /// then passes the CP by. The embedded store's commits are atomic, so the test makes CPs
    /// land late itself: a CP's change number is moved out of the feed's reach while the
    /// index polls, and put back after.
    #[tokio::test]
    async fn a_change_that_lands_after_a_poll_passed_it_is_indexed_once_settled() {
        let dir = tempfile::tempdir().unwrap();
        let store = EmbeddedStore::open(dir.path()).unwrap();
        let db = rusqlite::Connection::open(dir.path().join("cpmem.sqlite3")).unwrap();
        let seq_of = |id: Uuid| -> i64 {
            db.query_row(
                "SELECT change_seq FROM patterns WHERE id = ?1",
                [id.to_string()],
                |r| r.get(0),
            )
            .unwrap()
        };
        let move_change = |id: Uuid, to: i64| {
            db.execute(
                "UPDATE patterns SET change_seq = ?1 WHERE id = ?2",
                rusqlite::params![to, id.to_string()],
            )
            .unwrap()
        };
        let first = Duration::from_millis(100);
        let memory = LiveMemory::rereading_after(&[first, 20 * first]);
        let indexed = |id| memory.index.snapshot().get(&id).is_some();

        let late = create(&store, "Large rock").await;
        let seq = seq_of(late);
        move_change(late, -1);
        memory.catch_up(&store).await.unwrap();
        assert_eq!(
            memory.index.snapshot().seq,
            seq as u64,
            "the counter was read"
        );
        move_change(late, seq);
        // `catch_up` alone never reads again: the poll has passed the CP for good.
        memory.catch_up(&store).await.unwrap();
        assert!(!indexed(late));
        tokio::time::sleep(first).await;
        memory.reread_settled(&store).await.unwrap();
        assert!(indexed(late), "the first re-read found it");

        // One that lands after the first re-read too: the second finds it.
        let later = create(&store, "Small stone").await;
        let seq = seq_of(later);
        move_change(later, -1);
        memory.catch_up(&store).await.unwrap();
        tokio::time::sleep(first).await;
        memory.reread_settled(&store).await.unwrap();
        assert!(!indexed(later));
        move_change(later, seq);
        // A CP a poll saw is read again too, and changes nothing.
        let seen = create(&store, "Rubble").await;
        memory.catch_up(&store).await.unwrap();
        let snapshot = memory.index.snapshot();
        assert!(indexed(seen) && !indexed(later));
        tokio::time::sleep(first).await;
        memory.reread_settled(&store).await.unwrap();
        assert!(
            Arc::ptr_eq(&snapshot, &memory.index.snapshot()),
            "reading a known change again rebuilt the index"
        );
        tokio::time::sleep(20 * first).await;
        memory.reread_settled(&store).await.unwrap();
        assert!(indexed(later), "the second re-read found it");
    }
}
