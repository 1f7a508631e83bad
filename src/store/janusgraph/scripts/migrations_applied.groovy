// The migration steps recorded so far; none before the first step made the label.
m = graph.openManagement()
known = m.containsVertexLabel('schema_migration')
m.rollback()
if (!known) { return groovy.json.JsonOutput.toJson([]) }
groovy.json.JsonOutput.toJson(g.V().has('schema_migration', 'migration_scope', 'schema').toList().collect {
  [version: it.value('migration_version'), name: it.value('migration_name'), checksum: it.value('checksum')]
})
