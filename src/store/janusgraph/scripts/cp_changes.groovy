// The change feed after d.after: live CPs and tombstones, plus the latest sequence number.
after = d.after as long
latest = g.V().has('counter', 'ns', ns).values('seq').tryNext().orElse(0L)
live = g.V().has('cp', 'ns', ns).has('change_seq', gt(after)).toList().collect { cpOut(it) }
dead = g.V().has('tombstone', 'ns', ns).has('change_seq', gt(after)).toList().collect {
  [cp_id: it.value('cp_id'), change_seq: it.value('change_seq')]
}
answer([latest: latest, live: live, dead: dead])
