// What the namespace holds: for a restore (must it refuse?) and for a backup (did a write
// land while it read?). Plots are not counted: they belong to runs, which are.
n = { String label -> g.V().has(label, 'ns', ns).count().next() }
c = g.V().has('counter', 'ns', ns).tryNext().orElse(null)
seq = c == null ? 0L : (c.value('seq') as long)
answer([cps: n('cp'), audit: n('audit'), keys: n('api_key'), episodes: n('episode'),
        runs: n('training_run'),
        other: n('tombstone') + n('reward') + n('preload') + n('activation') + (seq > 0 ? 1 : 0),
        seq: seq, restoring: c != null && c.property('status').isPresent()])
