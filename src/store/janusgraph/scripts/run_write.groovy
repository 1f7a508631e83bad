// Creates (d.create) or replaces a training run's document; with d.activation also makes
// that the active selection (closing the previous one). Audits d.audit when given. With
// d.expect, replaces it only while its status is still d.expect.
v = byId('training_run', 'run_id', d.id)
if (d.create) {
  if (v != null) { return answer([error: 'conflict']) }
  v = graph.addVertex(T.label, 'training_run', 'ns', ns, 'run_id', d.id, 'created_us', d.created_us as long)
} else if (v == null) {
  return answer([error: 'not_found'])
} else if (d.expect != null && v.value('status') != d.expect) {
  return answer([error: 'changed'])
}
v.property('status', d.status)
v.property('doc', d.doc)
if (d.activation != null) {
  def previous = g.V().has('activation', 'ns', ns).hasNot('deactivated_us').toList()
  previous.each { it.property('deactivated_us', d.activation.activated_us as long) }
  setAll(graph.addVertex(T.label, 'activation', 'ns', ns), d.activation)
  if (d.audit != null) {
    d.audit.detail = answer([cps: new groovy.json.JsonSlurper().parseText(d.cps),
                             replaces: previous.isEmpty() ? null : previous[0].value('activation_id')])
  }
}
if (d.audit != null) { audit(d.audit) }
answer([ok: true])
