// Adds the `listed` edges of up to d.limit of this namespace's CPs stored before migration
// 0008, and marks the namespace's counter `listed_all` once none is left; then, if the
// counter is not yet `counted` (migration 0009), counts its CPs by status from those edges.
// Raising the counter makes two replicas doing this at once conflict (its value is locked),
// so no CP gets its edges twice and no count is overwritten by an older one. Answers whether
// CPs may be left.
findCounter()
if (counterVertex == null) { return answer([left: false]) }
if (!counterVertex.property('listed_all').isPresent()) {
  todo = g.V().has('cp', 'ns', ns).where(__.not(__.inE('listed'))).limit(d.limit as long).toList()
  todo.each { relist(it) }
  bump()
  if (todo.size() == (d.limit as long)) { return answer([left: true]) }
  counterVertex.property('listed_all', true)
} else if (counterVertex.property('counted').isPresent()) {
  return answer([left: false])
} else {
  bump()
}
recount()
answer([left: false])
