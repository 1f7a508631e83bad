-- CPs, their change feed, the audit log and API keys.
CREATE TABLE patterns (
    id            TEXT PRIMARY KEY,
    cp_num        INTEGER UNIQUE,
    name          TEXT NOT NULL,
    participant   TEXT,
    round         INTEGER,
    status        TEXT NOT NULL CHECK (status IN ('active', 'disabled')),
    status_reason TEXT,
    version       INTEGER NOT NULL,
    created_us    INTEGER NOT NULL,
    updated_us    INTEGER NOT NULL,
    episode_id    TEXT,
    change_seq    INTEGER NOT NULL,
    -- normalised name, situation and actions, for substring search
    search_text   TEXT NOT NULL,
    -- the CP's content as JSON (domain::PatternContent)
    content       TEXT NOT NULL
);
CREATE INDEX patterns_by_created ON patterns (created_us, id);
CREATE INDEX patterns_by_participant ON patterns (participant);
CREATE INDEX patterns_by_status ON patterns (status);
CREATE INDEX patterns_by_change ON patterns (change_seq);
CREATE INDEX patterns_by_episode ON patterns (episode_id);

-- Deleted CPs, so the change feed can tell caches to drop them.
CREATE TABLE pattern_tombstones (
    id         TEXT PRIMARY KEY,
    change_seq INTEGER NOT NULL
);
CREATE INDEX tombstones_by_change ON pattern_tombstones (change_seq);

-- One row: the last change sequence number handed out.
CREATE TABLE change_counter (
    only_row INTEGER PRIMARY KEY CHECK (only_row = 1),
    seq      INTEGER NOT NULL
);
INSERT INTO change_counter (only_row, seq) VALUES (1, 0);

CREATE TABLE audit_log (
    id             TEXT PRIMARY KEY,
    at_us          INTEGER NOT NULL,
    actor          TEXT NOT NULL,
    role           TEXT NOT NULL,
    action         TEXT NOT NULL,
    target         TEXT NOT NULL,
    before_version INTEGER,
    after_version  INTEGER,
    detail         TEXT NOT NULL
);
CREATE INDEX audit_by_time ON audit_log (at_us, id);
CREATE INDEX audit_by_target ON audit_log (target);

CREATE TABLE api_keys (
    id          TEXT PRIMARY KEY,
    name        TEXT NOT NULL,
    role        TEXT NOT NULL CHECK (role IN ('robot', 'operator', 'admin')),
    prefix      TEXT NOT NULL,
    secret_hash TEXT NOT NULL UNIQUE,
    created_us  INTEGER NOT NULL,
    revoked_us  INTEGER
);
