// Ends a restore: the counter takes the backup's value and loses its `restoring` mark.
c = g.V().has('counter', 'ns', ns).tryNext().orElse(null)
if (c == null || !c.property('status').isPresent()) { return answer([error: 'not_restoring']) }
c.property('seq', d.seq as long)
c.property('status').remove()
counterVertex = c
recount()
answer([ok: true])
