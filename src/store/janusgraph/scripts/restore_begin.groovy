// Starts a restore: the namespace's counter is marked `status: restoring` (and reset to 0)
// until restore_finish, so a restore that stops half-way is recognised as such. Without
// d.replace, refuses a namespace that holds anything.
c = g.V().has('counter', 'ns', ns).tryNext().orElse(null)
if (!d.replace) {
  if (c != null && c.property('status').isPresent()) { return answer([error: 'unfinished']) }
  held = ['cp', 'tombstone', 'audit', 'api_key', 'episode', 'reward', 'preload', 'training_run',
          'activation'].any { g.V().has(it, 'ns', ns).hasNext() }
  if (held || (c != null && (c.value('seq') as long) > 0L)) { return answer([error: 'not_empty']) }
}
// A restore writes every CP with its `listed` edges.
if (c == null) { c = graph.addVertex(T.label, 'counter', 'ns', ns, 'listed_all', true) }
c.property('seq', 0L)
c.property('status', 'restoring')
c.property('listed_all', true)
// Counted again when it ends.
(['counted'] + COUNT_KEYS.values()).each { k -> c.properties(k).each { it.remove() } }
answer([ok: true])
