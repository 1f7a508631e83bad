//! cpmem: an episodic team memory for human-robot teams.
//!
//! Collaboration patterns (CPs) that humans and robots discover in the MATRX
//! search-and-rescue task are stored as knowledge graphs, an RGCN learns which are
//! representative and effective, and a robot fetches them at episode start and asks
//! on every tick which of them hold.
//!
//! Dependencies point down only: `domain` ← `store` ← `api` ← `startup`, `cli`.
//! `console` (the operator's pages, which only call the API) is merged into `api`'s router.
//! `domain` does no I/O; `store` knows nothing of HTTP; `api` never sees SQL or Gremlin.

pub mod api;
pub mod auth;
pub mod backup;
pub mod cli;
pub mod config;
pub mod console;
pub mod domain;
pub mod importer;
pub mod jobs;
pub mod matching;
pub mod ml;
pub mod outcomes;
pub mod startup;
pub mod store;
pub mod telemetry;
