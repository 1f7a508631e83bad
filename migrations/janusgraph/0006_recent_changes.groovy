// The change counter's memory of its last few changes (a JSON list of [seq, cp_id, deleted]):
// a replica that is only a little behind reads just those CPs instead of scanning the
// namespace, which on Cassandra costs one read per CP, four times a second, per replica.
m = graph.openManagement()
if (m.containsPropertyKey('recent_changes')) {
  m.rollback()
  return 'present'
}
m.makePropertyKey('recent_changes').dataType(String).cardinality(org.janusgraph.core.Cardinality.SINGLE).make()
m.commit()
'applied'
