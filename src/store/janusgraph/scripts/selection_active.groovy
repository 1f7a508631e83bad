v = g.V().has('selection', 'ns', ns).has('active', true).tryNext().orElse(null)
if (v == null) { return answer(null) }
m = [:]
v.properties('selection_id', 'run_id', 'cps', 'activated_us').each { m[it.key()] = it.value() }
answer(m)
