// cpmem's graph schema: the paper's ontology (robot, participant, cp, situation, human_action,
// robot_action), the change feed, the audit log, API keys and the migration records.
// Runs as one management transaction; the graph uses schema.default=none, so anything not
// declared here (or in a later step) is refused.
//
// Every vertex the service owns carries `ns`, its namespace: test runs (and tenants) share one
// server without seeing each other. Composite indexes cover the lookups the store does.
m = graph.openManagement()
if (m.containsVertexLabel('cp')) {
  // Already applied by a process that died before recording it: the runner records it now.
  m.rollback()
  return 'present'
}

def key = { String name, Class type ->
  m.makePropertyKey(name).dataType(type).cardinality(org.janusgraph.core.Cardinality.SINGLE).make()
}

// identity and namespacing
ns = key('ns', String)
cpId = key('cp_id', String)
cpNum = key('cp_num', Integer)
name = key('name', String)
participant = key('participant', String)
round = key('round', Integer)
eventTime = key('event_time_us', Long)
status = key('status', String)
key('status_reason', String)
key('version', Long)
createdUs = key('created_us', Long)
key('updated_us', Long)
key('episode_id', String)
key('change_seq', Long)
key('search_text', String)
// the CP's content as the API gives it (JSON), so a read returns exactly what was written
key('content', String)
// outcome of the round the CP was used in
key('time_elapsed', Integer)
key('ticks_lasted', Integer)
key('remaining_rocks', Integer)
key('victim_harm', Integer)
key('success', Boolean)
// situation and action items (the paper's flattened view) and the full condition lists
key('object', String)
key('location', String)
key('actor', String)
key('action', String)
key('step', Integer)
key('conditions', String)
key('end_conditions', String)
// change counter
key('seq', Long)
// audit log (`actor` and `action` above are shared)
auditId = key('audit_id', String)
key('at_us', Long)
role = key('role', String)
target = key('target', String)
key('before_version', Long)
key('after_version', Long)
key('detail', String)
// API keys
keyId = key('key_id', String)
key('prefix', String)
secretHash = key('secret_hash', String)
key('revoked_us', Long)
// migration records
migrationScope = key('migration_scope', String)
migrationVersion = key('migration_version', Integer)
key('migration_name', String)
key('checksum', String)
key('applied_at', String)

['robot', 'participant', 'cp', 'situation', 'human_action', 'robot_action',
 'counter', 'tombstone', 'audit', 'api_key', 'schema_migration'].each { m.makeVertexLabel(it).make() }
m.makeEdgeLabel('has_cp').multiplicity(org.janusgraph.core.Multiplicity.MULTI).make()
m.makeEdgeLabel('has_situation').multiplicity(org.janusgraph.core.Multiplicity.ONE2ONE).make()
// MATRX allows five steps (domain::MAX_STEPS): k = 0..4 for both sides
(0..4).each { k ->
  m.makeEdgeLabel("has_human_action_${k}".toString()).multiplicity(org.janusgraph.core.Multiplicity.ONE2ONE).make()
  m.makeEdgeLabel("has_robot_action_${k}".toString()).multiplicity(org.janusgraph.core.Multiplicity.ONE2ONE).make()
}

def vl = { String l -> m.getVertexLabel(l) }
def index = { String indexName, String label, List keys, boolean unique ->
  b = m.buildIndex(indexName, org.apache.tinkerpop.gremlin.structure.Vertex.class)
  keys.each { b.addKey(it) }
  b.indexOnly(vl(label))
  if (unique) { b.unique() }
  b.buildCompositeIndex()
}
index('cpById', 'cp', [cpId], true)
index('cpByNum', 'cp', [ns, cpNum], true)
index('cpByNs', 'cp', [ns], false)
index('cpByStatus', 'cp', [ns, status], false)
index('cpByParticipant', 'cp', [ns, participant], false)
index('participantByName', 'participant', [ns, name], true)
index('robotByNs', 'robot', [ns], true)
index('counterByNs', 'counter', [ns], true)
index('tombstoneByNs', 'tombstone', [ns], false)
index('auditById', 'audit', [auditId], true)
index('auditByNs', 'audit', [ns], false)
index('auditByTarget', 'audit', [ns, target], false)
index('keyById', 'api_key', [keyId], true)
index('keyByHash', 'api_key', [ns, secretHash], true)
index('keyByNs', 'api_key', [ns], false)
index('migrationByScope', 'schema_migration', [migrationScope], false)
index('migrationByVersion', 'schema_migration', [migrationVersion], true)
m.commit()
'applied'
