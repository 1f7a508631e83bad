-- Robot episodes and the earlier study's rounds, preload pins and
-- reward statistics per (state, CP).
CREATE TABLE episodes (
    id              TEXT PRIMARY KEY,
    participant     TEXT NOT NULL,
    round           INTEGER NOT NULL,
    condition       TEXT,
    source          TEXT NOT NULL CHECK (source IN ('robot', 'import')),
    -- participant/condition/round of an imported round, so a re-import adds nothing
    import_key      TEXT UNIQUE,
    preload         TEXT NOT NULL,
    preload_source  TEXT NOT NULL,
    selection_id    TEXT,
    created_us      INTEGER NOT NULL,
    has_outcome     INTEGER NOT NULL DEFAULT 0,
    outcome_us      INTEGER,
    time_elapsed    INTEGER,
    remaining_rocks INTEGER,
    victim_harm     INTEGER,
    success         INTEGER
);
CREATE INDEX episodes_by_outcome ON episodes (has_outcome, condition, round);

-- The operator's pinned preload, in order.
CREATE TABLE preload_pins (
    position INTEGER PRIMARY KEY,
    cp_id    TEXT NOT NULL
);

CREATE TABLE reward_stats (
    state  TEXT NOT NULL,
    cp_id  TEXT NOT NULL,
    n      INTEGER NOT NULL,
    sum    REAL NOT NULL,
    PRIMARY KEY (state, cp_id)
);
