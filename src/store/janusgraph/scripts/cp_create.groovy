// Stores each CP of d.cps whose cp_num is not taken; all of them in this one transaction.
robot = g.V().has('robot', 'ns', ns).tryNext().orElse(null)
if (robot == null) { robot = graph.addVertex(T.label, 'robot', 'ns', ns, 'name', 'robot') }
results = []
for (c in d.cps) {
  if (c.props.cp_num != null) {
    def taken = g.V().has('cp', 'ns', ns).has('cp_num', c.props.cp_num as int).values('cp_id').tryNext().orElse(null)
    if (taken != null) { results << [conflict: taken]; continue }
  }
  def seq = bump()
  c.props.change_seq = seq
  def v = setAll(graph.addVertex(T.label, 'cp', 'ns', ns), c.props)
  robot.addEdge('has_cp', v)
  writeGraph(v, c.graph)
  audit(c.audit)
  results << [seq: seq]
}
answer(results)
