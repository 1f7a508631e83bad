// The key that opened an episode: only it (or an operator) reports the episode's rewards
// and outcome. Absent on imported rounds and on episodes opened before this step.
m = graph.openManagement()
if (m.containsPropertyKey('opened_by')) {
  m.rollback()
  return 'present'
}
m.makePropertyKey('opened_by').dataType(String).cardinality(org.janusgraph.core.Cardinality.SINGLE).make()
m.commit()
'applied'
