// Every value a script reads and then writes back depends on is locked
// (ConsistencyModifier.LOCK), so that on Cassandra two transactions that read the same value
// conflict at commit instead of both winning; BerkeleyJE's transactions already serialize.
// The loser is re-run and reads the winner's value:
// - the change counter (`counterByNs`, `seq`): two writes never get one sequence number,
//   and a namespace never gets two counters;
// - a CP's and a run's `version` and `status`: If-Match and conditional run saves;
// - reward statistics (`rewardByKey`, `n`, `sum`): no reward is lost;
// - participants and imported rounds (`participantByName`, `episodeByImportKey`): one each;
// - `deactivated_us`: two activations at once do not both stay active.
m = graph.openManagement()
lock = org.janusgraph.core.schema.ConsistencyModifier.LOCK
// (`keys` is a Gremlin name: the script's own are `lockedKeys` and `lockedIndexes`)
lockedKeys = ['seq', 'version', 'status', 'n', 'sum', 'deactivated_us'].collect { m.getPropertyKey(it) }
lockedIndexes = ['counterByNs', 'rewardByKey', 'participantByName', 'episodeByImportKey'].collect { m.getGraphIndex(it) }
locked = lockedKeys + lockedIndexes
if (locked.every { m.getConsistency(it) == lock }) {
  m.rollback()
  return 'present'
}
locked.each { m.setConsistency(it, lock) }
m.commit()
'applied'
