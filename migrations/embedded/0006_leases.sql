-- Leases replicas coordinate through (which one trains, which one files a scheduled run).
-- The embedded store has one process, but the same code path runs on it.
CREATE TABLE leases (
    name     TEXT PRIMARY KEY,
    holder   TEXT NOT NULL,
    until_us INTEGER NOT NULL
);
