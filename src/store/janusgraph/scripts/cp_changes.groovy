// The change feed after d.after, up to d.upto (the latest sequence number when absent): at
// most d.limit live CPs in sequence order, the range's tombstones (with d.tombstones), and
// the latest sequence number. Every replica asks four times a second; when nothing changed
// the counter alone answers. The live CPs come from the robot's `listed` edges by their
// change_seq index, so a call reads the changed CPs only, not every CP of the namespace.
after = d.after as long
latest = g.V().has('counter', 'ns', ns).values('seq').tryNext().orElse(0L)
if (latest <= after) { return answer([latest: latest, live: [], dead: []]) }
upto = d.upto == null ? latest : d.upto as long
robot = g.V().has('robot', 'ns', ns).tryNext().orElse(null)
live = robot == null ? [] :
  // In the index's order (see cp_list.groovy on `order()`). On Cassandra a commit's rows land
  // one by one, so an edge can be read before its CP's properties (a CP being created) or
  // after them (one being deleted). A CP without properties is skipped: the match index
  // reads each range of the feed again once it has settled (src/matching/live.rs).
  g.V(robot).outE('listed').has('change_seq', gt(after)).has('change_seq', lte(upto))
    .limit(d.limit as long).inV().has('cp_id').toList().collect { cpOut(it) }
dead = !d.tombstones ? [] : g.V().has('tombstone', 'ns', ns).has('change_seq', gt(after)).has('change_seq', lte(upto)).toList().collect {
  [cp_id: it.value('cp_id'), change_seq: it.value('change_seq')]
}
answer([latest: latest, live: live, dead: dead])
