// Stores each earlier-study round not stored yet (by participant/condition/round).
created = 0
present = 0
for (r in d.rounds) {
  if (g.V().has('episode', 'ns', ns).has('import_key', r.import_key).hasNext()) { present++; continue }
  setAll(graph.addVertex(T.label, 'episode', 'ns', ns), r)
  created++
}
d.audit.detail = answer([created: created, already_present: present])
audit(d.audit)
answer([created: created, already_present: present])
