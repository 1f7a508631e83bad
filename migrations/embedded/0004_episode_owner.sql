-- The key that opened an episode: only it (or an operator) reports the episode's rewards
-- and outcome. NULL for imported rounds and for episodes opened before this step.
ALTER TABLE episodes ADD COLUMN opened_by TEXT;
