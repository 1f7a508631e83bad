// Reads (d.set absent) or replaces the operator's pinned preload.
v = g.V().has('preload', 'ns', ns).tryNext().orElse(null)
before = v == null ? '[]' : v.value('pins')
if (d.set == null) { return before }
if (v == null) { v = graph.addVertex(T.label, 'preload', 'ns', ns) }
v.property('pins', d.set)
d.audit.detail = answer([before: new groovy.json.JsonSlurper().parseText(before),
                         after: new groovy.json.JsonSlurper().parseText(d.set)])
audit(d.audit)
answer([ok: true])
