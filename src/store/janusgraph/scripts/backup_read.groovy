// One page of one kind of record of the namespace, for a backup: every property but `ns`,
// in key order (d.label; d.key and d.key2 order it, d.after/d.after2 start after a key).
// With d.one: the namespace's only vertex of that label, or null. With d.runs: the plots
// named d.names of those runs.
props = { v ->
  def m = [:]
  v.properties().each { if (it.key() != 'ns') { m[it.key()] = it.value() } }
  m
}
if (d.runs != null) {
  def out = []
  d.runs.each { r ->
    d.names.each { n ->
      g.V().has('run_plot', 'ns', ns).has('run_id', r).has('plot_name', n).toList().each { out << props(it) }
    }
  }
  return answer(out)
}
if (d.one) {
  v = g.V().has(d.label, 'ns', ns).tryNext().orElse(null)
  return answer(v == null ? null : props(v))
}
t = g.V().has(d.label, 'ns', ns)
if (d.after != null) {
  t = d.key2 == null ? t.has(d.key, gt(d.after))
                     : t.or(__.has(d.key, gt(d.after)), __.has(d.key, d.after).has(d.key2, gt(d.after2)))
}
t = t.order().by(d.key)
if (d.key2 != null) { t = t.by(d.key2) }
answer(t.limit(d.limit as long).toList().collect { props(it) })
