if (g.V().has('schema_migration', 'migration_version', d.version as int).hasNext()) { return answer([recorded: false]) }
graph.addVertex(T.label, 'schema_migration', 'migration_scope', 'schema', 'migration_version', d.version as int,
                'migration_name', d.name, 'checksum', d.checksum, 'applied_at', d.applied_at)
answer([recorded: true])
