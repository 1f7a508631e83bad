// Every activation, newest first (d.active: only the one not yet deactivated).
t = g.V().has('activation', 'ns', ns)
if (d.active) { t = t.hasNot('deactivated_us') }
answer(t.order().by('activated_us', desc).by('activation_id', desc).toList().collect { v ->
  def m = [:]
  v.properties('doc', 'deactivated_us').each { m[it.key()] = it.value() }
  m
})
