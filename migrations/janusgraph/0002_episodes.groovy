// Robot episodes and the earlier study's rounds, the operator's preload pins, training
// selections and reward statistics per (state, CP). One management transaction.
// Every index here is restricted to a label made in this step, so it is ENABLED at once
// even where its keys already exist (no reindex).
m = graph.openManagement()
if (m.containsVertexLabel('episode')) {
  m.rollback()
  return 'present'
}

def key = { String name, Class type ->
  m.makePropertyKey(name).dataType(type).cardinality(org.janusgraph.core.Cardinality.SINGLE).make()
}
def existing = { String name -> m.getPropertyKey(name) }

key('condition', String)
key('source', String)
importKey = key('import_key', String)
key('preload', String)
key('preload_source', String)
selectionId = key('selection_id', String)
key('has_outcome', Boolean)
key('outcome_us', Long)
key('pins', String)
key('run_id', String)
key('cps', String)
active = key('active', Boolean)
key('activated_us', Long)
state = key('state', String)
key('n', Long)
key('sum', Double)

episode = m.makeVertexLabel('episode').make()
preload = m.makeVertexLabel('preload').make()
selection = m.makeVertexLabel('selection').make()
reward = m.makeVertexLabel('reward').make()

def index = { String indexName, label, List keys, boolean unique ->
  b = m.buildIndex(indexName, org.apache.tinkerpop.gremlin.structure.Vertex.class)
  keys.each { b.addKey(it) }
  b.indexOnly(label)
  if (unique) { b.unique() }
  b.buildCompositeIndex()
}
ns = existing('ns')
index('episodeById', episode, [existing('episode_id')], true)
index('episodeByImportKey', episode, [ns, importKey], true)
index('episodeByNs', episode, [ns], false)
index('preloadByNs', preload, [ns], true)
index('selectionById', selection, [selectionId], true)
index('selectionByActive', selection, [ns, active], false)
index('rewardByKey', reward, [ns, state, existing('cp_id')], true)
index('rewardByNs', reward, [ns], false)
m.commit()
'applied'
