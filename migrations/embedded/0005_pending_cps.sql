-- A CP a robot stores may wait for an operator: status 'pending' (cps.robot_writes).
-- SQLite cannot change a CHECK constraint in place, so the table is rebuilt as it was,
-- with the wider check, its rows and its indexes.
CREATE TABLE patterns_next (
    id            TEXT PRIMARY KEY,
    cp_num        INTEGER UNIQUE,
    name          TEXT NOT NULL,
    participant   TEXT,
    round         INTEGER,
    status        TEXT NOT NULL CHECK (status IN ('active', 'disabled', 'pending')),
    status_reason TEXT,
    version       INTEGER NOT NULL,
    created_us    INTEGER NOT NULL,
    updated_us    INTEGER NOT NULL,
    episode_id    TEXT,
    change_seq    INTEGER NOT NULL,
    search_text   TEXT NOT NULL,
    content       TEXT NOT NULL
);
INSERT INTO patterns_next (id, cp_num, name, participant, round, status, status_reason, version,
                           created_us, updated_us, episode_id, change_seq, search_text, content)
    SELECT id, cp_num, name, participant, round, status, status_reason, version,
           created_us, updated_us, episode_id, change_seq, search_text, content
    FROM patterns;
DROP TABLE patterns;
ALTER TABLE patterns_next RENAME TO patterns;
CREATE INDEX patterns_by_created ON patterns (created_us, id);
CREATE INDEX patterns_by_participant ON patterns (participant);
CREATE INDEX patterns_by_status ON patterns (status);
CREATE INDEX patterns_by_change ON patterns (change_seq);
CREATE INDEX patterns_by_episode ON patterns (episode_id);
