-- Training runs: each run is one JSON document (status, progress, result) beside the columns
-- listings order and filter on. Plots are kept in the store too, so any replica can serve them.
CREATE TABLE training_runs (
    seq        INTEGER PRIMARY KEY AUTOINCREMENT,
    id         TEXT NOT NULL UNIQUE,
    status     TEXT NOT NULL,
    created_us INTEGER NOT NULL,
    doc        TEXT NOT NULL
);
CREATE INDEX training_runs_status ON training_runs (status);

CREATE TABLE training_run_plots (
    run_id TEXT NOT NULL REFERENCES training_runs (id) ON DELETE CASCADE,
    name   TEXT NOT NULL,
    svg    TEXT NOT NULL,
    PRIMARY KEY (run_id, name)
);

-- Which run's selection robots get; the newest row with deactivated_us NULL is active,
-- and the rows before it are the history.
CREATE TABLE selection_activations (
    seq            INTEGER PRIMARY KEY AUTOINCREMENT,
    id             TEXT NOT NULL UNIQUE,
    run_id         TEXT NOT NULL REFERENCES training_runs (id),
    doc            TEXT NOT NULL,
    activated_us   INTEGER NOT NULL,
    deactivated_us INTEGER
);
CREATE UNIQUE INDEX selection_activations_one_active ON selection_activations ((1)) WHERE deactivated_us IS NULL;
