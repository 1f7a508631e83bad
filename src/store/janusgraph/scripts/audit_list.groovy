// Audit entries newest first, keyset cursor on (at_us, audit_id).
t = g.V().has('audit', 'ns', ns)
if (d.target != null) { t = t.has('target', d.target) }
if (d.action != null) { t = t.has('action', d.action) }
if (d.actor != null) { t = t.has('actor', d.actor) }
if (d.from_us != null) { t = t.has('at_us', gte(d.from_us as long)) }
if (d.to_us != null) { t = t.has('at_us', lt(d.to_us as long)) }
if (d.after_key != null) {
  k = d.after_key as long
  t = t.or(__.has('at_us', lt(k)), __.has('at_us', k).has('audit_id', lt(d.after_id)))
}
AUDIT_KEYS = ['audit_id', 'at_us', 'actor', 'role', 'action', 'target', 'before_version',
              'after_version', 'detail'] as String[]
answer(t.order().by('at_us', desc).by('audit_id', desc).limit(d.limit as long).toList().collect { v ->
  def m = [:]
  v.properties(AUDIT_KEYS).each { m[it.key()] = it.value() }
  m
})
