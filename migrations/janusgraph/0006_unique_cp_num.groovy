// A CP number is unique in its namespace on every storage backend. BerkeleyJE's transactions
// already refuse a second one; on Cassandra two transactions that both found the number free
// would both commit, so the index is locked (ConsistencyModifier.LOCK): the second to commit
// fails on the lock, is re-run, and then finds the number taken.
m = graph.openManagement()
index = m.getGraphIndex('cpByNum')
lock = org.janusgraph.core.schema.ConsistencyModifier.LOCK
if (m.getConsistency(index) == lock) {
  m.rollback()
  return 'present'
}
m.setConsistency(index, lock)
m.commit()
'applied'
