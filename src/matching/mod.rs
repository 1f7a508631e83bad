//! Answering a robot's tick: which active CPs hold for the facts it observes, best
//! first, and which one to start. Reads only memory kept current by [`live`]; the
//! tick path never queries the store.

pub mod decision;
pub mod facts;
pub mod index;
pub mod live;
pub mod tick;

pub use decision::{AgentState, Contributor, UcbScore, choose, ucb_scores};
pub use facts::{FactInput, LocationInput, NormFact, normalize_facts};
pub use index::{
    Entry, Hit, Key, MatchIndex, Matches, Memory, Scope, Snapshot, Source, Standing, TruthTable,
};
pub use live::LiveMemory;
pub use tick::{StopReason, Tick, TickAnswer};
