// The change feed after d.after: live CPs and tombstones, plus the latest sequence number.
// Nothing changed: the counter alone answers. A few changes: the counter's memory of its
// last changes names them. Otherwise: a scan of the namespace.
after = d.after as long
c = g.V().has('counter', 'ns', ns).tryNext().orElse(null)
latest = c == null ? 0L : (c.value('seq') as long)
if (latest <= after) { return answer([latest: latest, live: [], dead: []]) }
recent = c.property('recent_changes').isPresent() ? slurp(c.value('recent_changes')) : []
if (!recent.isEmpty() && (recent[0][0] as long) <= after + 1L && (recent[-1][0] as long) == latest) {
  // Each CP's last change wins: one created and then deleted is only a tombstone.
  lastChange = [:]
  recent.findAll { (it[0] as long) > after }.each { lastChange[it[1]] = it }
  live = []
  dead = []
  lastChange.each { id, change ->
    if (change[2]) {
      dead << [cp_id: id, change_seq: change[0] as long]
    } else {
      v = findCp(id)
      if (v != null) { live << cpOut(v) }
    }
  }
  return answer([latest: latest, live: live, dead: dead])
}
live = g.V().has('cp', 'ns', ns).has('change_seq', gt(after)).toList().collect { cpOut(it) }
dead = g.V().has('tombstone', 'ns', ns).has('change_seq', gt(after)).toList().collect {
  [cp_id: it.value('cp_id'), change_seq: it.value('change_seq')]
}
answer([latest: latest, live: live, dead: dead])
