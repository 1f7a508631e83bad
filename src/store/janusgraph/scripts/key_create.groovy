if (g.V().has('api_key', 'ns', ns).has('secret_hash', d.key.secret_hash).hasNext()) {
  return answer([error: 'conflict'])
}
setAll(graph.addVertex(T.label, 'api_key', 'ns', ns), d.key)
audit(d.audit)
answer([ok: true])
