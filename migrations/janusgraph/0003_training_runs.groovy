// Training runs (one JSON document each), their SVG plots, and the history of activated
// selections. One management transaction; the indexes are restricted to the labels made
// here, so they are ENABLED at once.
m = graph.openManagement()
if (m.containsVertexLabel('training_run')) {
  m.rollback()
  return 'present'
}
def key = { String name, Class type ->
  m.makePropertyKey(name).dataType(type).cardinality(org.janusgraph.core.Cardinality.SINGLE).make()
}
key('doc', String)
plotName = key('plot_name', String)
key('svg', String)
activationId = key('activation_id', String)
key('deactivated_us', Long)

run = m.makeVertexLabel('training_run').make()
plot = m.makeVertexLabel('run_plot').make()
activation = m.makeVertexLabel('activation').make()

def index = { String indexName, label, List keys, boolean unique ->
  b = m.buildIndex(indexName, org.apache.tinkerpop.gremlin.structure.Vertex.class)
  keys.each { b.addKey(it) }
  b.indexOnly(label)
  if (unique) { b.unique() }
  b.buildCompositeIndex()
}
ns = m.getPropertyKey('ns')
runId = m.getPropertyKey('run_id')
index('runById', run, [runId], true)
index('runByNs', run, [ns], false)
index('runByStatus', run, [ns, m.getPropertyKey('status')], false)
index('plotByName', plot, [ns, runId, plotName], true)
index('activationById', activation, [activationId], true)
index('activationByNs', activation, [ns], false)
m.commit()
'applied'
