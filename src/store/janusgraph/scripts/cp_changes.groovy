// The change feed after d.after: live CPs and tombstones, plus the latest sequence number.
// Every replica asks four times a second; when nothing changed the counter alone answers,
// since the scan costs a read per CP on Cassandra.
after = d.after as long
latest = g.V().has('counter', 'ns', ns).values('seq').tryNext().orElse(0L)
if (latest <= after) { return answer([latest: latest, live: [], dead: []]) }
live = g.V().has('cp', 'ns', ns).has('change_seq', gt(after)).toList().collect { cpOut(it) }
dead = g.V().has('tombstone', 'ns', ns).has('change_seq', gt(after)).toList().collect {
  [cp_id: it.value('cp_id'), change_seq: it.value('change_seq')]
}
answer([latest: latest, live: live, dead: dead])
