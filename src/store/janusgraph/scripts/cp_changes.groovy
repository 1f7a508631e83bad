// The change feed after d.after: live CPs and tombstones, plus the latest sequence number.
// Every replica asks four times a second; when nothing changed the counter alone answers.
// The live CPs come from the robot's `listed` edges by their change_seq index, so a change
// costs a read of the changed CPs only, not of every CP of the namespace.
after = d.after as long
latest = g.V().has('counter', 'ns', ns).values('seq').tryNext().orElse(0L)
if (latest <= after) { return answer([latest: latest, live: [], dead: []]) }
robot = g.V().has('robot', 'ns', ns).tryNext().orElse(null)
live = robot == null ? [] :
  g.V(robot).outE('listed').has('change_seq', gt(after)).inV().toList().collect { cpOut(it) }
dead = g.V().has('tombstone', 'ns', ns).has('change_seq', gt(after)).toList().collect {
  [cp_id: it.value('cp_id'), change_seq: it.value('change_seq')]
}
answer([latest: latest, live: live, dead: dead])
