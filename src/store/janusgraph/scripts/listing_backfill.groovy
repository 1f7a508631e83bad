// Adds the `listed` edges of up to d.limit of this namespace's CPs stored before migration
// 0008, and marks the namespace's counter `listed_all` once none is left. Raising the counter
// makes two replicas doing this at once conflict (its value is locked), so no CP gets its
// edges twice. Answers whether CPs may be left.
findCounter()
if (counterVertex == null || counterVertex.property('listed_all').isPresent()) { return answer([left: false]) }
todo = g.V().has('cp', 'ns', ns).where(__.not(__.inE('listed'))).limit(d.limit as long).toList()
todo.each { relist(it) }
bump()
if (todo.size() < (d.limit as long)) { counterVertex.property('listed_all', true) }
answer([left: todo.size() == (d.limit as long)])
