// How many of a namespace's CPs are active, disabled and pending, kept on its counter vertex
// by every CP write, so counting a whole namespace (the console's "N CPs match", with or
// without a status) reads one vertex instead of every `listed` edge: 0.6 s at 100,000 CPs.
// Every write that changes them also raises `seq`, whose lock (0007) orders those writes, so
// they need no lock of their own.
//
// `counted` on the counter says the counts are whole: the store counts a namespace without
// it when it opens it (after the `listed` edges of 0008), and until then counts edges.
m = graph.openManagement()
wanted = ['active_cps': Long.class, 'disabled_cps': Long.class, 'pending_cps': Long.class,
          'counted': Boolean.class]
missing = wanted.findAll { name, type -> !m.containsPropertyKey(name) }
if (missing.isEmpty()) {
  m.rollback()
  return 'present'
}
missing.each { name, type ->
  m.makePropertyKey(name).dataType(type).cardinality(org.janusgraph.core.Cardinality.SINGLE).make()
}
m.commit()
'applied'
