// Leases replicas coordinate through: one `lease` vertex per name and namespace. The keys
// are locked (ConsistencyModifier.LOCK) so that two replicas taking the same lease at once
// conflict at commit on every storage backend, Cassandra included, instead of both winning.
m = graph.openManagement()
if (m.containsVertexLabel('lease')) {
  m.rollback()
  return 'present'
}
def key = { String name, Class type ->
  m.makePropertyKey(name).dataType(type).cardinality(org.janusgraph.core.Cardinality.SINGLE).make()
}
leaseName = key('lease_name', String)
holder = key('holder', String)
until = key('until_us', Long)
lease = m.makeVertexLabel('lease').make()
index = m.buildIndex('leaseByName', org.apache.tinkerpop.gremlin.structure.Vertex.class)
    .addKey(m.getPropertyKey('ns')).addKey(leaseName).indexOnly(lease).unique().buildCompositeIndex()
lock = org.janusgraph.core.schema.ConsistencyModifier.LOCK
m.setConsistency(index, lock)
m.setConsistency(holder, lock)
m.setConsistency(until, lock)
m.commit()
'applied'
