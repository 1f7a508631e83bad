// One batch of a restore, in one transaction: every record as the backup holds it (ids,
// versions, timestamps and change sequence numbers given, never raised through bump()).
robot = g.V().has('robot', 'ns', ns).tryNext().orElse(null)
if (robot == null && !d.cps.isEmpty()) { robot = graph.addVertex(T.label, 'robot', 'ns', ns, 'name', 'robot') }
d.cps.each { c ->
  def v = setAll(graph.addVertex(T.label, 'cp', 'ns', ns), c.props)
  robot.addEdge('has_cp', v)
  writeGraph(v, c.graph)
  relist(v)
}
d.tombstones.each { t ->
  graph.addVertex(T.label, 'tombstone', 'ns', ns, 'cp_id', t.cp_id, 'change_seq', t.change_seq as long)
}
d.audit.each { audit(it) }
d.keys.each { setAll(graph.addVertex(T.label, 'api_key', 'ns', ns), it) }
d.episodes.each { setAll(graph.addVertex(T.label, 'episode', 'ns', ns), it) }
d.rewards.each { r ->
  graph.addVertex(T.label, 'reward', 'ns', ns, 'state', r.state, 'cp_id', r.cp_id,
                  'n', r.n as long, 'sum', r.sum as double)
}
if (d.pins != null) { graph.addVertex(T.label, 'preload', 'ns', ns, 'pins', d.pins) }
d.runs.each { setAll(graph.addVertex(T.label, 'training_run', 'ns', ns), it) }
d.plots.each { setAll(graph.addVertex(T.label, 'run_plot', 'ns', ns), it) }
d.activations.each { setAll(graph.addVertex(T.label, 'activation', 'ns', ns), it) }
answer([ok: true])
