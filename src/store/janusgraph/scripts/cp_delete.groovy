// Deletes a CP and its graph, leaving a tombstone for the change feed.
v = findCp(d.id)
if (v == null) { return answer([error: 'not_found']) }
d.audit.before_version = v.value('version') as long
d.audit.detail = answer([cp_num: v.property('cp_num').isPresent() ? v.value('cp_num') : null,
                      name: v.value('name')])
graph.addVertex(T.label, 'tombstone', 'ns', ns, 'cp_id', d.id, 'change_seq', bump())
tally(v.value('status'), null)
dropGraph(v)
v.remove()
audit(d.audit)
answer([ok: true])
