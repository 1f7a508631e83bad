// Stores each CP of d.cps whose cp_num is not taken; all of them in this one transaction.
// Everything is looked up before the first vertex is added (see the prelude).
robot = g.V().has('robot', 'ns', ns).tryNext().orElse(null)
nums = d.cps.collect { it.props.cp_num }.findAll { it != null }.collect { it as int }
taken = [:]
if (!nums.isEmpty()) {
  g.V().has('cp', 'ns', ns).has('cp_num', within(nums)).toList().each { taken[it.value('cp_num')] = it.value('cp_id') }
}
findParticipants(d.cps.collect { it.graph.participant })
findCounter()
if (robot == null) { robot = graph.addVertex(T.label, 'robot', 'ns', ns, 'name', 'robot') }
results = []
for (c in d.cps) {
  def num = c.props.cp_num == null ? null : c.props.cp_num as int
  if (num != null && taken.containsKey(num)) { results << [conflict: taken[num]]; continue }
  def seq = bump()
  c.props.change_seq = seq
  tally(null, c.props.status)
  def v = setAll(graph.addVertex(T.label, 'cp', 'ns', ns), c.props)
  if (num != null) { taken[num] = c.props.cp_id }
  robot.addEdge('has_cp', v)
  writeGraph(v, c.graph)
  relist(v)
  audit(c.audit)
  results << [seq: seq]
}
answer(results)
