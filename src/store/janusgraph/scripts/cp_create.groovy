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
// Which CPs are written, before any write, so the counter is raised once for them all.
results = []
todo = []
for (c in d.cps) {
  def num = c.props.cp_num == null ? null : c.props.cp_num as int
  if (num != null && taken.containsKey(num)) { results << [conflict: taken[num]]; continue }
  if (num != null) { taken[num] = c.props.cp_id }
  results << [seq: null]
  todo << [c, results.size() - 1]
}
if (todo.isEmpty()) { return answer(results) }
if (robot == null) { robot = graph.addVertex(T.label, 'robot', 'ns', ns, 'name', 'robot') }
seq = reserve(todo.size() as long)
created = [:].withDefault { 0 }
for (t in todo) {
  def (c, i) = t
  c.props.change_seq = seq
  results[i].seq = seq++
  created[c.props.status] += 1
  def v = setAll(graph.addVertex(T.label, 'cp', 'ns', ns), c.props)
  robot.addEdge('has_cp', v)
  writeGraph(v, c.graph)
  relist(v)
  audit(c.audit)
}
moveCounts(created)
answer(results)
