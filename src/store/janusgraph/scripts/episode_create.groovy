// A robot's episode and its audit entry.
setAll(graph.addVertex(T.label, 'episode', 'ns', ns), d.props)
audit(d.audit)
answer([ok: true])
