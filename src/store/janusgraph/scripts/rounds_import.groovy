// Stores each earlier-study round of this batch not stored yet (by participant/condition/
// round). Counts go on from `d.before`, the batches before this one; the last batch writes
// the import's one audit entry with the totals.
created = d.before.created
present = d.before.already_present
for (r in d.rounds) {
  if (g.V().has('episode', 'ns', ns).has('import_key', r.import_key).hasNext()) { present++; continue }
  setAll(graph.addVertex(T.label, 'episode', 'ns', ns), r)
  created++
}
if (d.audit != null) {
  d.audit.detail = answer([created: created, already_present: present])
  audit(d.audit)
}
answer([created: created, already_present: present])
